"""The compiled IK solver: C source generated from a first-order box bundle, built and loaded.

:mod:`~pipeline.runtime.ccode.generate` writes ``softik_ik.h``/``softik_ik.c`` from a
bundle's arrays; :mod:`~pipeline.runtime.ccode.write` puts them in a folder safely;
:mod:`~pipeline.runtime.ccode.library` compiles them with the system C compiler (cached by
content) and calls them through ctypes. numpy and the standard library only.
"""

"""Builds quadgen._kernels from c_src/ (hand-written) and generated/ (CasADi output).

CasADi is not needed here: generated/ is committed.
"""
import numpy
from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "quadgen._kernels",
            sources=["c_src/module.c", "c_src/args.c", "generated/quadgen_kernels.c"],
            include_dirs=["c_src", "generated", numpy.get_include()],
            extra_compile_args=["-std=c99", "-O3", "-Wall", "-Wextra", "-Werror", "-fno-math-errno"],
        )
    ]
)

"""The package's one compiled part (everything else is in pyproject.toml): the kernels of
service/geometry/_kernels.c (hand features, the scores' cosines, quaternion and Euler conversions, the
hand-local chain, contact distances and the contact refinement's solver), plain C loaded with ctypes
(service/geometry/native.py). ISO C99 keeps floating-point contraction off; -fno-math-errno only drops the
errno branch after sqrt (the outputs are the same)."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "service.geometry._kernels",
            ["service/geometry/_kernels.c"],
            extra_compile_args=["-O3", "-std=c99", "-fno-math-errno"],
            libraries=["m"],
        )
    ]
)

"""The package's one compiled part (everything else is in pyproject.toml): the contact refinement's solver,
plain C loaded with ctypes (service/geometry/contact_solver.py)."""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "service.geometry._contacts",
            ["service/geometry/_contacts.c"],
            extra_compile_args=["-O2", "-std=c99"],
            libraries=["m"],
        )
    ]
)

"""Generates the intercept.v1 stubs from the repository's proto/ while the wheel is built.

The proto folder is found at ../../proto (a build from the repository, which is what
`pip install ./clients/python` does) or at $INTERCEPT_PROTO_DIR. The generated modules are the
top-level package `intercept.v1` (protoc's Python output follows the proto package), with
type stubs (.pyi) beside them.
"""

import os
import pathlib

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = pathlib.Path(__file__).resolve().parent
PROTO_DIR = pathlib.Path(os.environ.get("INTERCEPT_PROTO_DIR", HERE.parent.parent / "proto"))
PROTO = pathlib.Path("intercept") / "v1" / "intercept.proto"


class BuildPyWithStubs(build_py):
    def run(self):
        super().run()
        import grpc_tools
        from grpc_tools import protoc

        if not (PROTO_DIR / PROTO).is_file():
            raise RuntimeError(f"{PROTO_DIR / PROTO} not found: build from the repository or set INTERCEPT_PROTO_DIR")
        out = pathlib.Path(self.build_lib)
        well_known = pathlib.Path(grpc_tools.__file__).parent / "_proto"
        args = [
            "grpc_tools.protoc",
            f"-I{PROTO_DIR}",
            f"-I{well_known}",
            f"--python_out={out}",
            f"--pyi_out={out}",
            f"--grpc_python_out={out}",
            str(PROTO_DIR / PROTO),
        ]
        if protoc.main(args) != 0:
            raise RuntimeError("grpc_tools.protoc failed on " + str(PROTO_DIR / PROTO))
        for package in (out / "intercept", out / "intercept" / "v1"):
            (package / "__init__.py").touch()


setup(cmdclass={"build_py": BuildPyWithStubs})

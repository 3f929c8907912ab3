"""Packaging hook; the project's metadata is in pyproject.toml.

The wheel ships the Hydra configs: ``conf/`` (at the repository root, where the stages, DVC and
the tests read it) is copied into the build as ``pipeline/conf``, which
:mod:`pipeline.resources` finds in an installed wheel. An editable install copies nothing and
reads the checkout's ``conf/``. MANIFEST.in puts ``conf/`` into the sdist.
"""

from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildPyWithConf(build_py):
    """build_py, then conf/**/*.yaml into <build_lib>/pipeline/conf (not in editable mode)."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        root = Path(__file__).resolve().parent / "conf"
        target = Path(self.build_lib) / "pipeline" / "conf"
        for source in sorted(root.rglob("*.yaml")):
            dest = target / source.relative_to(root)
            self.mkpath(str(dest.parent))
            self.copy_file(str(source), str(dest))


setup(cmdclass={"build_py": BuildPyWithConf})

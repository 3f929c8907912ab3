"""Where the Hydra configs are: the checkout's ``conf/`` or the copy shipped in the wheel.

``conf/`` lives at the repository root (the stages, DVC's ``params:`` and the tests read it
there). A wheel carries a copy as ``pipeline/conf`` (``setup.py`` copies it at build time), so a
non-editable install finds its configs without a checkout; an editable install or a source tree
has no ``pipeline/conf`` and uses the repository's ``conf/`` in place.
"""

from __future__ import annotations

from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parent


def find_conf(package_dir: Path) -> Path:
    """The config folder for the package at ``package_dir``: its shipped ``conf/`` if it has one
    (an installed wheel), else ``conf/`` beside it (a checkout). Either must hold config.yaml."""
    for candidate in (package_dir / "conf", package_dir.parent / "conf"):
        if (candidate / "config.yaml").is_file():
            return candidate
    raise FileNotFoundError(f"no Hydra configs: neither {package_dir / 'conf'} (an installed wheel) nor "
                            f"{package_dir.parent / 'conf'} (a checkout) holds config.yaml")


def conf_dir() -> Path:
    """This installation's config folder (see the module doc)."""
    return find_conf(PACKAGE_DIR)

"""The setup script of colcon's ament_python build; the configuration is pyproject.toml's, which setuptools reads.

``colcon build`` runs ``setup.py egg_info build install --single-version-externally-managed install_data`` in the
source directory. ``colcon build --symlink-install`` runs ``setup.py develop`` in its build directory, where it
links this file, the packages and the data files but not pyproject.toml and README.md: they are linked there too,
so both builds read the same configuration. pip (``pip install .``, ``pip install -e .``) runs this file through
setuptools' PEP 517 backend. There is no setup.cfg on purpose: with one, colcon would take the package's options
(its data files among them) from setup.cfg alone.
"""

from pathlib import Path
from typing import Any

from setuptools import Distribution, setup


def _link_configuration_into_build_directory() -> None:
    """Run from colcon's build directory (a symlinked setup.py there): link pyproject.toml and README.md beside it."""
    script = Path("setup.py")
    if not (script.is_symlink() and script.resolve() == Path(__file__).resolve()):
        return
    source = (script.parent / script.readlink()).parent
    for name in ("pyproject.toml", "README.md"):
        link = Path(name)
        if link.is_symlink() and not link.exists():
            link.unlink()
        if not link.exists():
            link.symlink_to(source / name)


class _Distribution(Distribution):
    """pyproject.toml's ``requires-python`` kept as the string a ``setup()`` argument would be: colcon reads the
    configured options back as Python literals, which a ``SpecifierSet`` is not."""

    def parse_config_files(self, *args: Any, **kwargs: Any) -> None:
        super().parse_config_files(*args, **kwargs)
        for holder in (self, self.metadata):
            value = getattr(holder, "python_requires", None)
            if value is not None and not isinstance(value, str):
                holder.python_requires = str(value)


_link_configuration_into_build_directory()
setup(distclass=_Distribution)

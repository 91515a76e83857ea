"""Finding the bundled data/, templates/ and docs/ folders, in an installed wheel or in a checkout."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def resource_dir(kind: str) -> Path:
    """The folder of bundled resources of one kind.

    Parameters
    ----------
    kind : str
        ``"data"``, ``"templates"`` or ``"docs"``.

    Returns
    -------
    path : Path
        The packaged folder (wheel install) or the repository's top-level folder (checkout or
        editable install).
    """
    packaged = Path(str(files("yterm_gen"))) / kind
    checkout = Path(__file__).resolve().parents[1] / kind
    for candidate in (packaged, checkout):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError(f"{kind}/ is neither packaged with yterm_gen nor in the source tree")


def data_path(*parts: str) -> Path:
    """A path inside the bundled data folder.

    Parameters
    ----------
    *parts : str
        Path components below ``data/``.

    Returns
    -------
    path : Path
        The file or folder (not checked for existence).
    """
    return resource_dir("data").joinpath(*parts)


def default_platform_path() -> Path:
    """The bundled platform file of the thesis's hexapod."""
    return data_path("platforms", "colivri.toml")

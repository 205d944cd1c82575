"""The repository folders that ship with the code: dataset recipes and locks (`datasets/`), trained
policies (`policies/`) and the JSON schemas (`eval/*.schema.json`).

In a checkout, or an editable install of one, they are the repository's top-level folders. A wheel
(`pip install .`, `pip install git+...`) carries copies of them inside the package, in
`sbdata/_shipped/<folder>/` (pyproject.toml maps them there).
"""

from pathlib import Path

PACKAGE = Path(__file__).resolve().parent


def shipped(folder: str) -> Path:
    """The shipped folder `folder` ("datasets", "policies" or "eval"): inside the package when installed
    from a wheel, else at the repository root."""
    inside = PACKAGE / "_shipped" / folder
    return inside if inside.is_dir() else PACKAGE.parent / folder

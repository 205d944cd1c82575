"""Publishing and downloading datasets: `pack` an archive plus an index entry; `download` it back, safely.

A remote is an HTTP(S) folder with an `index.json`:

    {"format": 1, "datasets": {"<id>": {"url": "<archive URL, absolute or relative to the index>",
                                         "bytes": <size>, "sha256": "<hex>"}}}

An archive is a gzip'd tar of the dataset directory's files (`data/metadata.json`,
`data/main_data.hdf5`). `download` checks the size and sha256 before it opens the archive, refuses
absolute paths, `..`, links and any member the lock does not list, checks the extracted files against
the lock, and only then moves the dataset into place; on any failure an installed copy stays as it was.
Minari's own remotes (`hf://...`) are passed to `minari.download_dataset`.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
import shutil
import tarfile
import tempfile
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path, PurePosixPath

from sbdata.datasets.generate import dataset_dir, install_dir, minari_root, staging_dir
from sbdata.datasets.locks import compare, file_digests, read_lock
from sbdata.datasets.recipes import DatasetError, get_recipe, parse_id
from sbdata.jsonfiles import directory_problem, write_json

INDEX_NAME = "index.json"
TIMEOUT_S = 60.0


def _archive_name(dataset_id: str) -> str:
    p = parse_id(dataset_id)
    return f"{p['scenario']}/{p['name']}-v{p['version']}.tar.gz"


def pack(dataset_id: str, out_dir: str | Path) -> dict:
    """Write a reproducible archive of the installed dataset under `out_dir` and add it to `out_dir/index.json`."""
    if problem := directory_problem(out_dir):
        raise DatasetError(f"pack directory {out_dir}: {problem}")
    src = dataset_dir(dataset_id)
    if not (src / "data" / "metadata.json").exists():
        raise DatasetError(
            f"dataset {dataset_id} is not installed under {minari_root()}: generate or download it first"
        )
    out_dir = Path(out_dir)
    archive = out_dir / _archive_name(dataset_id)
    archive.parent.mkdir(parents=True, exist_ok=True)
    raw = io.BytesIO()
    with tarfile.open(fileobj=raw, mode="w", format=tarfile.PAX_FORMAT) as tar:
        for path in sorted(p for p in src.rglob("*") if p.is_file()):
            info = tarfile.TarInfo(path.relative_to(src).as_posix())
            info.size = path.stat().st_size
            info.mode, info.mtime, info.uid, info.gid, info.uname, info.gname = 0o644, 0, 0, 0, "", ""
            with path.open("rb") as f:
                tar.addfile(info, f)
    tmp = archive.with_suffix(".partial")
    with tmp.open("wb") as f, gzip.GzipFile(fileobj=f, mode="wb", mtime=0, filename="") as gz:
        gz.write(raw.getvalue())
    tmp.replace(archive)
    data = archive.read_bytes()
    entry = {
        "url": archive.relative_to(out_dir).as_posix(),
        "bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
    }
    index_path = out_dir / INDEX_NAME
    index = json.loads(index_path.read_text()) if index_path.exists() else {"format": 1, "datasets": {}}
    index["datasets"][dataset_id] = entry
    write_json(index_path, index)
    return {"id": dataset_id, "archive": str(archive), **entry}


def _fetch(url: str, what: str) -> urllib.response.addinfourl:
    try:
        return urllib.request.urlopen(url, timeout=TIMEOUT_S)  # noqa: S310 - http(s) only, checked below
    except urllib.error.HTTPError as exc:
        raise DatasetError(f"{what} {url}: HTTP {exc.code} {exc.reason}") from exc
    except (urllib.error.URLError, OSError) as exc:
        raise DatasetError(f"{what} {url}: cannot connect ({getattr(exc, 'reason', exc)})") from exc


def _index_url(remote: str) -> str:
    scheme = urllib.parse.urlparse(remote).scheme
    if scheme not in ("http", "https"):
        raise DatasetError(f"remote {remote!r} is not an http(s) URL or a Minari hf:// remote")
    return remote if remote.endswith(".json") else remote.rstrip("/") + "/" + INDEX_NAME


def read_index(remote: str) -> dict:
    url = _index_url(remote)
    with _fetch(url, "remote index") as r:
        body = r.read()
    try:
        index = json.loads(body)
        datasets = index["datasets"]
        if not isinstance(datasets, dict):
            raise TypeError("datasets is not an object")
    except (ValueError, KeyError, TypeError) as exc:
        raise DatasetError(f"remote index {url} is not a dataset index: {exc}") from exc
    return index


def _download(url: str, dest: Path, size: int) -> str:
    """Stream `url` to `dest`; the sha256. `DatasetError` if it is cut short or longer than announced."""
    h = hashlib.sha256()
    got = 0
    with _fetch(url, "dataset archive") as r, dest.open("wb") as f:
        for block in iter(lambda: r.read(1 << 20), b""):
            got += len(block)
            if got > size:
                raise DatasetError(f"dataset archive {url} is larger than the {size} bytes its index announces")
            h.update(block)
            f.write(block)
    if got != size:
        raise DatasetError(f"dataset archive {url} is truncated: got {got} of {size} bytes")
    return h.hexdigest()


def safe_members(tar: tarfile.TarFile, allowed: set[str] | None) -> list[tarfile.TarInfo]:
    """The archive's members after checking each; `DatasetError` naming the first unsafe one."""
    members = tar.getmembers()
    for m in members:
        name = PurePosixPath(m.name)
        if name.is_absolute() or m.name.startswith("/"):
            raise DatasetError(f"archive member {m.name!r} has an absolute path")
        if ".." in name.parts:
            raise DatasetError(f"archive member {m.name!r} climbs out of the dataset directory with '..'")
        if m.issym() or m.islnk():
            raise DatasetError(f"archive member {m.name!r} is a link")
        if not (m.isfile() or m.isdir()):
            raise DatasetError(f"archive member {m.name!r} is not a regular file")
        if m.isfile() and allowed is not None and name.as_posix() not in allowed:
            raise DatasetError(f"archive member {m.name!r} is not a file of this dataset (expected {sorted(allowed)})")
        if m.isfile() and allowed is None and name.parts[0] != "data":
            raise DatasetError(f"archive member {m.name!r} is outside data/")
    return members


def _check_entry(dataset_id: str, entry, remote: str) -> tuple[str, int, str]:
    """(archive URL, size in bytes, sha256) of an index entry; `DatasetError` naming what is wrong with it."""
    where = f"remote index {remote}: entry {dataset_id}"
    if not isinstance(entry, dict):
        raise DatasetError(f"{where} is not an object with url, bytes and sha256")
    missing = sorted({"url", "bytes", "sha256"} - set(entry))
    if missing:
        raise DatasetError(f"{where} lacks {', '.join(missing)}")
    size, sha256, url = entry["bytes"], entry["sha256"], entry["url"]
    if isinstance(size, bool) or not isinstance(size, int) or size <= 0:
        raise DatasetError(f"{where}: bytes must be a whole number > 0, got {size!r}")
    if not (isinstance(sha256, str) and len(sha256) == 64 and all(c in "0123456789abcdef" for c in sha256)):
        raise DatasetError(f"{where}: sha256 must be 64 lowercase hex digits, got {sha256!r}")
    if not isinstance(url, str) or not url:
        raise DatasetError(f"{where}: url must be a non-empty string, got {url!r}")
    absolute = urllib.parse.urljoin(_index_url(remote), url)
    if urllib.parse.urlparse(absolute).scheme not in ("http", "https"):
        raise DatasetError(f"{where}: archive URL {absolute!r} is not http(s); only http(s) archives are fetched")
    return absolute, size, sha256


def download(dataset_id: str, remote: str, force: bool = False) -> Path:
    """Install `dataset_id` from `remote` (see the module docstring); returns its directory."""
    parse_id(dataset_id)
    target = dataset_dir(dataset_id)
    if (target / "data" / "metadata.json").exists() and not force:
        raise DatasetError(f"dataset {dataset_id} is already installed at {target}: pass --force to replace it")
    if remote.startswith("hf://"):
        return _download_minari(dataset_id, remote, force)
    recipe = get_recipe(dataset_id)
    lock = read_lock(recipe)
    index = read_index(remote)
    entry = index["datasets"].get(dataset_id)
    if entry is None:
        raise DatasetError(
            f"remote {remote} has no dataset {dataset_id} (it has {', '.join(sorted(index['datasets'])) or 'none'})"
        )
    url, size, sha256 = _check_entry(dataset_id, entry, remote)
    staging = staging_dir(minari_root())
    try:
        archive = staging / "archive.tar.gz"
        digest = _download(url, archive, size)
        if digest != sha256:
            raise DatasetError(f"dataset archive {url} is corrupted: sha256 {digest}, the index says {sha256}")
        unpacked = staging / "dataset"
        try:
            with tarfile.open(archive, "r:gz") as tar:
                members = safe_members(tar, set(lock["files"]))
                tar.extractall(unpacked, members=members, filter="data")
        except (tarfile.TarError, EOFError, OSError) as exc:
            raise DatasetError(f"dataset archive {url} cannot be unpacked: {exc}") from exc
        problems = compare(lock, lock["arrays"], file_digests(unpacked))
        if problems:
            raise DatasetError(f"downloaded {dataset_id} does not match its lock: " + "; ".join(problems))
        install_dir(unpacked, target)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return target


def _download_minari(dataset_id: str, remote: str, force: bool) -> Path:
    """Minari's own download from an hf:// remote, into a private root, then installed like ours."""
    import minari

    target = dataset_dir(dataset_id)
    staging = Path(tempfile.mkdtemp(dir=minari_root().parent if minari_root().parent.exists() else None))
    previous = {k: os.environ.get(k) for k in ("MINARI_REMOTE", "MINARI_DATASETS_PATH")}
    try:
        os.environ["MINARI_REMOTE"] = remote
        os.environ["MINARI_DATASETS_PATH"] = str(staging)
        try:
            minari.download_dataset(dataset_id, force_download=force)
        except Exception as exc:  # minari raises many types; report them as one
            raise DatasetError(f"minari could not download {dataset_id} from {remote}: {exc}") from exc
        install_dir(staging / dataset_id, target)
    finally:
        for k, v in previous.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        shutil.rmtree(staging, ignore_errors=True)
    return target

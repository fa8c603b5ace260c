"""Reading and writing point-cloud files: PLY, PCD and XYZ through open3d, and NPZ arrays.

open3d reads a truncated or malformed file without complaint (it returns garbage or fewer points),
so every file's header is checked against its size or row count first. NPZ files are loaded with
``allow_pickle=False``: no file can run code.
"""

from __future__ import annotations

import io
import logging
import os
import zipfile
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gxprob import _lazy
from gxprob.errors import CloudError, FileFormatError, GxprobError
from gxprob.geometry.pointcloud import PointCloud

__all__ = [
    "CLOUD_ARRAYS",
    "MAX_CLOUD_FILE",
    "MAX_CLOUD_POINTS",
    "cloud_from_npz",
    "read_cloud",
    "read_npz_arrays",
    "write_cloud",
]

FloatArray = NDArray[np.float64]
logger = logging.getLogger(__name__)


def read_cloud(path: str | os.PathLike[str], viewpoint: ArrayLike | None = None) -> PointCloud:
    """Read ``.ply``, ``.pcd``, ``.xyz`` or ``.npz``; see :meth:`PointCloud.from_file`."""
    p = Path(path)
    ext = _check_extension(p)
    if not p.is_file():
        raise FileFormatError(f"{p}: no such file; check the path")
    size = p.stat().st_size
    if size > MAX_CLOUD_FILE:
        raise FileFormatError(
            f"{p} is {size} bytes, more than the {MAX_CLOUD_FILE} of a cloud file; refused "
            "before reading (downsample the cloud first)"
        )
    with p.open("rb") as f:
        data = f.read(size + 1)  # a file that grew meanwhile reads one byte more
    if len(data) > size:
        raise FileFormatError(f"{p} grew while it was read; write it whole, then read it")
    if not data:
        raise FileFormatError(f"{p}: the file is empty; write the cloud again")
    if ext == ".npz":
        cloud = _from_npz(data, str(p))
        return cloud if viewpoint is None else PointCloud(cloud.points, cloud.normals, viewpoint)
    expected, stored_vp = _HEADER_CHECKS[ext](data, p)
    if expected > MAX_CLOUD_POINTS:
        raise FileFormatError(
            f"{p} declares {expected} points, more than {MAX_CLOUD_POINTS}; downsample it first"
        )
    o3d = _lazy.open3d()
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        pcd = o3d.io.read_point_cloud(str(p), format=ext[1:])
    pts = np.asarray(pcd.points)
    if len(pts) != expected or expected == 0:
        raise FileFormatError(
            f"{p}: read {len(pts)} points but the file declares {expected}; it is truncated, "
            f"malformed or holds no points: export it again as {ext}"
        )
    normals = np.asarray(pcd.normals) if pcd.has_normals() else None
    finite = np.isfinite(pts).all(axis=1)
    if normals is not None and (
        not np.isfinite(normals[finite]).all()
        or np.any(np.linalg.norm(normals[finite], axis=1) < 1e-9)
    ):
        logger.warning("%s: some normals are zero or not finite; normals dropped", p)
        normals = None
    if not finite.all():
        logger.info("%s: dropped %d points with NaN or inf", p, int((~finite).sum()))
        pts = pts[finite]
        normals = None if normals is None else normals[finite]
        if len(pts) == 0:
            raise FileFormatError(f"{p}: no finite point in the file")
    return PointCloud(pts, normals=normals, viewpoint=stored_vp if viewpoint is None else viewpoint)


def write_cloud(cloud: PointCloud, path: str | os.PathLike[str], *, ascii: bool = False) -> Path:
    """Write ``.ply``, ``.pcd``, ``.xyz`` or ``.npz``; see :meth:`PointCloud.to_file`."""
    p = Path(path)
    ext = _check_extension(p)
    if not p.parent.is_dir():
        raise FileFormatError(f"{p}: the folder {p.parent} does not exist; create it first")
    if len(cloud) == 0:
        raise CloudError(f"refusing to write an empty cloud to {p}: there is nothing to read back")
    tmp = p.with_name(f".{p.stem}.{os.getpid()}.tmp{ext}")
    try:
        if ext == ".npz":
            tmp.write_bytes(cloud.to_bytes())
        else:
            o3d = _lazy.open3d()
            with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
                ok = o3d.io.write_point_cloud(str(tmp), cloud.to_open3d(), write_ascii=bool(ascii))
            if not ok:
                raise FileFormatError(f"{p}: open3d could not write the file; check permissions")
            if ext == ".xyz" and cloud.normals is not None:
                logger.info("%s: .xyz holds points only; normals not written", p)
            if cloud.viewpoint is not None and ext in (".ply", ".pcd"):
                tmp.write_bytes(_with_viewpoint(tmp.read_bytes(), ext, cloud.viewpoint))
        os.replace(tmp, p)
    finally:
        tmp.unlink(missing_ok=True)
    return p


def cloud_from_npz(data: bytes, source: str) -> PointCloud:
    """A cloud from NPZ bytes (``allow_pickle=False``); corrupt bytes raise FileFormatError."""
    return _from_npz(data, source)


# -- file helpers ---------------------------------------------------------------------------------
_EXTENSIONS = (".npz", ".pcd", ".ply", ".xyz")
_PLY_SIZES = {
    **dict.fromkeys(("char", "uchar", "int8", "uint8"), 1),
    **dict.fromkeys(("short", "ushort", "int16", "uint16"), 2),
    **dict.fromkeys(("int", "uint", "float", "int32", "uint32", "float32"), 4),
    **dict.fromkeys(("double", "float64"), 8),
}
_VP_COMMENT = b"comment gxprob viewpoint"


def _check_extension(p: Path) -> str:
    ext = p.suffix.lower()
    if ext not in _EXTENSIONS:
        raise FileFormatError(
            f"{p}: unknown point-cloud extension {ext or '(none)'!r}; use one of "
            f"{', '.join(_EXTENSIONS)} (convert other formats with open3d or PCL first)"
        )
    return ext


#: Most points a cloud file or a stored view may hold (a 4-megapixel depth frame): the point count
#: of an npz is read from its array headers and refused before any array is decompressed.
MAX_CLOUD_POINTS = 4_000_000
#: Largest cloud file read (bytes), checked before it is read: an ASCII PLY of
#: :data:`MAX_CLOUD_POINTS` points with normals fits.
MAX_CLOUD_FILE = 512 << 20
#: Largest ``.npy`` header read (numpy's own default ceiling).
_NPY_HEADER_MAX = 10_000
#: The arrays of a cloud's npz: name -> shape, ``None`` standing for the row count.
CLOUD_ARRAYS: dict[str, tuple[int | None, ...]] = {
    "points": (None, 3),
    "normals": (None, 3),
    "viewpoint": (3,),
}


def read_npz_arrays(
    data: bytes,
    source: str,
    shapes: dict[str, tuple[int | None, ...]],
    *,
    required: tuple[str, ...],
    max_rows: int,
) -> dict[str, np.ndarray]:
    """The arrays of npz bytes, every bound checked before anything is decompressed.

    From the zip directory and each member's ``.npy`` header (a few hundred bytes inflated): at most
    the members of ``shapes`` and each once, each member's declared uncompressed size at most what
    its largest allowed shape needs, a numeric dtype (no objects: ``allow_pickle=False`` too), the
    shape of ``shapes`` with at most ``max_rows`` rows, and a declared size that the member holds.
    Only then are the arrays read. Errors name ``source``, never the file's content.

    Parameters
    ----------
    data : bytes
        The npz file's bytes.
    source : str
        What to call the file in a message (its path, or "the stored cloud").
    shapes : dict
        Allowed array names -> shape, ``None`` for the row count (the same for every array).
    required : tuple of str
        Names that must be present.
    max_rows : int
        The most rows an array may declare.

    Returns
    -------
    dict
        Name -> array.

    Raises
    ------
    FileFormatError
        Not an npz, an unexpected member, a bound exceeded, a corrupt member.
    """
    if not isinstance(data, bytes | bytearray | memoryview):
        raise FileFormatError(f"{source}: expected bytes, got {type(data).__name__}")
    allowed = ", ".join(repr(k) for k in shapes)
    try:
        with zipfile.ZipFile(io.BytesIO(bytes(data))) as zf:
            infos = zf.infolist()
            names = [i.filename.removesuffix(".npy") for i in infos]
            if len(infos) > len(shapes) or len(set(names)) != len(names):
                raise FileFormatError(
                    f"{source}: an npz of {len(infos)} members; it may hold only the arrays "
                    f"{allowed}, each once: it was not written by gxprob"
                )
            if set(names) - set(shapes) or set(required) - set(names):
                raise FileFormatError(
                    f"{source}: expected arrays {allowed} (of which {list(required)} are needed), "
                    "got others: it was not written by gxprob"
                )
            for info, name in zip(infos, names, strict=True):
                _check_npz_member(zf, info, shapes[name], max_rows, f"{source}: array {name!r}")
        with np.load(io.BytesIO(bytes(data)), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except FileFormatError:
        raise
    except (OSError, ValueError, EOFError, KeyError, MemoryError, zipfile.BadZipFile) as exc:
        raise FileFormatError(
            f"{source} is not a valid npz ({type(exc).__name__}); it is corrupt or was not "
            "written by gxprob"
        ) from exc


def _check_npz_member(
    zf: zipfile.ZipFile,
    info: zipfile.ZipInfo,
    shape: tuple[int | None, ...],
    max_rows: int,
    what: str,
) -> None:
    """One member's declared size, dtype and shape, from the zip directory and its .npy header."""
    most = _NPY_HEADER_MAX + 64 + 8 * int(np.prod([max_rows if d is None else d for d in shape]))
    if info.file_size > most:
        raise FileFormatError(
            f"{what} declares {info.file_size} bytes uncompressed, more than the {most} bytes "
            f"of {max_rows} rows; refused before decompressing"
        )
    with zf.open(info) as member:
        major, _ = np.lib.format.read_magic(member)
        if major not in (1, 2):
            raise FileFormatError(f"{what}: unknown .npy format version {major}")
        read_header = (
            np.lib.format.read_array_header_1_0
            if major == 1
            else np.lib.format.read_array_header_2_0
        )
        declared_shape, _, dtype = read_header(member, max_header_size=_NPY_HEADER_MAX)
    if dtype.hasobject or dtype.kind not in "fiu" or dtype.itemsize > 8:
        raise FileFormatError(f"{what} has the dtype {dtype}; a gxprob npz holds numbers only")
    fits = len(declared_shape) == len(shape) and all(
        (d is None and 0 <= n <= max_rows) or n == d
        for n, d in zip(declared_shape, shape, strict=False)
    )
    if not fits:
        dims = ["n" if d is None else str(d) for d in shape]
        wanted = f"({', '.join(dims)}{',' if len(dims) == 1 else ''})"
        raise FileFormatError(
            f"{what} declares the shape {declared_shape}; expected {wanted} with n at most "
            f"{max_rows}; refused before decompressing"
        )
    declared = int(np.prod(declared_shape, dtype=np.float64)) * dtype.itemsize
    if declared > info.file_size:
        raise FileFormatError(
            f"{what} declares shape {declared_shape} ({declared} bytes) but holds "
            f"{info.file_size} bytes; the file is corrupt"
        )


def _from_npz(data: bytes, source: str) -> PointCloud:
    arrays = read_npz_arrays(
        data, source, CLOUD_ARRAYS, required=("points",), max_rows=MAX_CLOUD_POINTS
    )
    try:
        return PointCloud(arrays["points"], arrays.get("normals"), arrays.get("viewpoint"))
    except GxprobError as exc:
        raise FileFormatError(f"{source} holds an invalid cloud: {exc}") from exc


def _header_lines(data: bytes, end_token: bytes, p: Path, kind: str) -> tuple[list[list[str]], int]:
    """Tokenised header lines up to and including the line starting with ``end_token``."""
    lines: list[list[str]] = []
    pos = 0
    while True:
        nl = data.find(b"\n", pos)
        if nl < 0 or len(lines) > 1000:
            raise FileFormatError(
                f"{p}: the {kind} header never ends; the file is truncated or not {kind}"
            )
        tokens = data[pos:nl].decode("latin-1").split()
        pos = nl + 1
        lines.append(tokens)
        if tokens and tokens[0].encode() == end_token:
            return lines, pos


def _check_ply(data: bytes, p: Path) -> tuple[int, FloatArray | None]:
    """Validate a PLY header against the file size; return the vertex count and the viewpoint."""
    if not data.startswith(b"ply"):
        raise FileFormatError(
            f"{p}: not a PLY file (it does not start with 'ply'); check the extension"
        )
    lines, body = _header_lines(data, b"end_header", p, "PLY")
    fmt, vp = "", None
    elements: list[
        tuple[str, int, list[str | None]]
    ] = []  # name, count, property types (None: list)
    try:
        for t in lines:
            if t[:1] == ["format"]:
                fmt = t[1]
            elif t[:1] == ["element"]:
                count = int(t[2])
                if count < 0:
                    raise ValueError(f"negative element count {count}")
                elements.append((t[1], count, []))
            elif t[:1] == ["property"]:
                elements[-1][2].append(None if t[1] == "list" else t[1])
            elif " ".join(t).encode().startswith(_VP_COMMENT):
                vp = np.array([float(x) for x in t[3:6]])
        sizes = [
            [None if ty is None else _PLY_SIZES[ty] for ty in props] for _, _, props in elements
        ]
        i_vertex = [name for name, _, _ in elements].index("vertex")
    except (IndexError, ValueError, KeyError) as exc:
        raise FileFormatError(
            f"{p}: malformed PLY header ({exc!r}); export the file again"
        ) from exc
    n_vertex = elements[i_vertex][1]
    before = elements[: i_vertex + 1]
    if fmt.startswith("binary") and all(None not in s for s in sizes[: i_vertex + 1]):
        needed = sum(count * sum(s) for (_, count, _), s in zip(before, sizes, strict=False))
        if len(data) - body < needed:
            raise FileFormatError(
                f"{p}: truncated PLY: the header declares {n_vertex} vertices ({needed} bytes) but "
                f"only {len(data) - body} bytes follow; export the file again"
            )
    elif fmt == "ascii":
        n_rows = sum(count for _, count, _ in before)
        _check_ascii_rows(data[body:], n_rows, len(elements[i_vertex][2]), p, "PLY")
    elif not fmt.startswith("binary"):
        raise FileFormatError(f"{p}: unknown PLY format {fmt!r}")
    return n_vertex, vp


def _check_pcd(data: bytes, p: Path) -> tuple[int, FloatArray | None]:
    """Validate a PCD header; return the declared point count and the viewpoint (if not default)."""
    lines, body = _header_lines(data, b"DATA", p, "PCD")
    fields = {t[0]: t[1:] for t in lines if t and not t[0].startswith("#")}
    try:
        n = int(fields["POINTS"][0])
        if n < 0:
            raise ValueError(f"negative point count {n}")
        vpf = [float(x) for x in fields.get("VIEWPOINT", ["0", "0", "0", "1", "0", "0", "0"])]
        counts = [int(c) for c in fields.get("COUNT", ["1"] * len(fields["FIELDS"]))]
        row_bytes = sum(int(z) * c for z, c in zip(fields["SIZE"], counts, strict=True))
        kind = fields["DATA"][0]
    except (KeyError, IndexError, ValueError) as exc:
        raise FileFormatError(f"{p}: malformed PCD header ({exc!r}); it is not a PCD file") from exc
    if kind == "ascii":
        _check_ascii_rows(data[body:], n, sum(counts), p, "PCD")
    elif kind == "binary" and len(data) - body < n * row_bytes:
        raise FileFormatError(
            f"{p}: truncated PCD: the header declares {n} points ({n * row_bytes} bytes) but only "
            f"{len(data) - body} bytes follow; export the file again"
        )
    vp = np.array(vpf[:3]) if vpf != [0, 0, 0, 1, 0, 0, 0] else None
    return n, vp


def _check_ascii_rows(body: bytes, n_rows: int, n_tokens: int, p: Path, kind: str) -> None:
    """The ``n_rows``-th data row of an ASCII file exists and holds ``n_tokens`` values."""
    rows = body.split(b"\n", n_rows)
    if n_rows and (len(rows) < n_rows or len(rows[n_rows - 1].split()) < n_tokens):
        raise FileFormatError(
            f"{p}: truncated ASCII {kind}: fewer than {n_rows} complete rows; export it again"
        )


def _check_xyz(data: bytes, p: Path) -> tuple[int, None]:
    """Count the non-blank lines of an XYZ file: open3d must read one point from each."""
    del p
    return sum(1 for line in data.splitlines() if line.strip()), None


_HEADER_CHECKS = {".ply": _check_ply, ".pcd": _check_pcd, ".xyz": _check_xyz}


def _with_viewpoint(data: bytes, ext: str, vp: FloatArray) -> bytes:
    """Record the viewpoint in a PLY comment or the PCD VIEWPOINT line written by open3d."""
    xyz = " ".join(repr(float(x)) for x in vp).encode()
    if ext == ".ply":
        end = data.index(b"end_header")
        return data[:end] + _VP_COMMENT + b" " + xyz + b"\n" + data[end:]
    start = data.index(b"VIEWPOINT")
    stop = data.index(b"\n", start)
    return data[:start] + b"VIEWPOINT " + xyz + b" 1 0 0 0" + data[stop:]

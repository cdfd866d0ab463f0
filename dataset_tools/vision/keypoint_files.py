"""2D keypoint files from pose estimators -> ``Keypoints2D``.

Formats:
- DeepLabCut CSV: header rows ``scorer``, optionally ``individuals`` (multi-animal), ``bodyparts``,
  ``coords`` (x, y[, likelihood]); one or more index columns (frame number, or image path parts
  for labelled data). Empty cells are missing points.
- DeepLabCut H5: the same table as a pandas "table" (PyTables) in key ``df_with_missing``; read
  with h5py alone (the column labels are stored as protocol-0 pickles of strings and tuples,
  decoded by an unpickler that refuses every class).
- SLEAP analysis HDF5: ``tracks`` (n_tracks, 2, n_nodes, n_frames) as h5py reads it, NaN where
  missing, ``node_names``, ``track_names``, optional ``point_scores`` (n_tracks, n_nodes, n_frames).
- Plain CSV (also what ``smsl-dataset track`` writes): a header ``frame,time_s,NAME_x,NAME_y,
  NAME_confidence,...`` (``time_s`` and the confidence columns optional).

Points whose likelihood/score is below ``threshold`` become missing (NaN, confidence 0). Times
are frame / fps; the frame rate comes from the caller (an argument or the video's).
Several animals (DeepLabCut individuals, SLEAP tracks) become names ``individual/bodypart``
unless one is chosen.
"""

from __future__ import annotations

import csv
import io
import pickle
from pathlib import Path

import numpy as np

from dataset_tools.files import InputError, number_cells, write_text_atomic
from dataset_tools.retarget.keypoints import Keypoints2D

FORMATS = ("dlc-csv", "dlc-h5", "sleap-h5", "csv")


def _finish(path: Path, frames: np.ndarray, names: list[str], xy: np.ndarray, conf: np.ndarray, fps: float | None,
            threshold: float, fmt: str, camera: str | None, extra: dict | None = None) -> Keypoints2D:
    """Common tail: threshold, NaN handling, times from frame numbers."""
    if fps is None or not np.isfinite(fps) or fps <= 0:
        raise InputError("no frame rate: pass --fps (or a video to take it from)", path)
    xy = np.asarray(xy, dtype=float)
    conf = np.asarray(conf, dtype=float)
    missing = ~np.isfinite(xy).all(axis=-1) | ~np.isfinite(conf) | (conf < threshold)
    xy[missing] = np.nan
    conf = np.where(missing, 0.0, np.clip(conf, 0.0, 1.0))
    frames = np.asarray(frames, dtype=float)
    if frames.size > 1 and not np.all(np.diff(frames) > 0):
        raise InputError("frame numbers do not increase (rows out of order or repeated)", path)
    prov = {"source": str(path), "format": fmt, "fps": float(fps), "threshold": threshold, **(extra or {})}
    return Keypoints2D(tuple(names), frames / fps, xy, conf, camera if camera is not None else path.stem, prov)


def _group_columns(columns: list[tuple[str, ...]], path: Path, individual: str | None) -> tuple[list[str], list[dict]]:
    """(scorer, [individual,] bodypart, coord) column labels -> keypoint names and, per keypoint,
    the column index of x, y and likelihood."""
    multi = any(len(c) == 4 for c in columns)
    individuals = sorted({c[1] for c in columns}) if multi else []
    if individual is not None:
        if not multi:
            raise InputError(f"--individual {individual}: the file has no individuals (single-animal)", path)
        if individual not in individuals:
            raise InputError(f"no individual '{individual}' (have: {', '.join(individuals)})", path)
    names: list[str] = []
    where: dict[str, dict] = {}
    for i, col in enumerate(columns):
        if multi:
            _, ind, part, coord = col
            if individual is not None and ind != individual:
                continue
            name = part if individual is not None or len(individuals) == 1 else f"{ind}/{part}"
        else:
            _, part, coord = col
            name = part
        if name not in where:
            where[name] = {}
            names.append(name)
        where[name][coord] = i
    for name in names:
        if "x" not in where[name] or "y" not in where[name]:
            raise InputError(f"keypoint '{name}' lacks an x or y column", path)
    return names, [where[n] for n in names]


def _assemble(values: np.ndarray, names: list[str], cols: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    n_t = values.shape[0]
    xy = np.stack([np.stack([values[:, c["x"]], values[:, c["y"]]], axis=-1) for c in cols], axis=1)
    conf = np.stack([values[:, c["likelihood"]] if "likelihood" in c else np.ones(n_t) for c in cols], axis=1)
    return xy, conf


def _frame_numbers(index: list[list[str]], path: Path) -> np.ndarray:
    """Frame numbers from the index column, or row order for image-path indices."""
    first = [row[0] if row else "" for row in index]
    try:
        return np.array([int(float(v)) for v in first], dtype=float)
    except ValueError:
        return np.arange(len(index), dtype=float)  # labelled data: image paths, one row per image


def read_dlc_csv(path: Path | str, fps: float | None, threshold: float = 0.0, individual: str | None = None,
                 camera: str | None = None) -> Keypoints2D:
    path = Path(path)
    rows = _read_csv_rows(path)
    levels = []
    for row in rows[:4]:
        if row and row[0].strip().lower() in ("scorer", "individuals", "bodyparts", "coords"):
            levels.append(row)
        else:
            break
    names_of_levels = [r[0].strip().lower() for r in levels]
    if names_of_levels not in (["scorer", "bodyparts", "coords"], ["scorer", "individuals", "bodyparts", "coords"]):
        raise InputError(
            f"not a DeepLabCut CSV: header rows {names_of_levels or [rows[0][:1] if rows else []]}, expected "
            "scorer, [individuals,] bodyparts, coords", path)
    coords_row = levels[-1]
    n_index = 0
    while n_index < len(coords_row) and coords_row[n_index].strip() not in ("x", "y", "likelihood"):
        n_index += 1
    if n_index == 0 or n_index == len(coords_row):
        raise InputError("DeepLabCut CSV: no x/y/likelihood columns in the coords row", path)
    width = len(coords_row)
    columns = [tuple(r[i].strip() for r in levels) for i in range(n_index, width)]
    names, cols = _group_columns(columns, path, individual)
    body = rows[len(levels):]
    if not body:
        raise InputError("DeepLabCut CSV has a header but no rows", path)
    values = number_cells(body, width, path, first_row=len(levels) + 1, column_label=lambda i: str(i + 1),
                          skip=n_index, allow_short=True)
    frames = _frame_numbers([row[:n_index] for row in body], path)
    xy, conf = _assemble(values, names, cols)
    scorer = columns[0][0]
    return _finish(path, frames, names, xy, conf, fps, threshold, "dlc-csv", camera, {"scorer": scorer})


def _read_csv_rows(path: Path) -> list[list[str]]:
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError("file not found", path) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot be read as text ({exc})", path) from None
    rows = [r for r in csv.reader(io.StringIO(text)) if r]
    if not rows:
        raise InputError("empty file", path)
    return rows


class _StringsOnlyUnpickler(pickle.Unpickler):
    """Unpickles lists, tuples, dicts, strings and numbers only: any class reference is refused."""

    def find_class(self, module, name):
        raise pickle.UnpicklingError(f"refusing to load {module}.{name}")


def _unpickle_attr(raw, path: Path, what: str):
    data = bytes(raw) if not isinstance(raw, bytes) else raw
    try:
        return _StringsOnlyUnpickler(io.BytesIO(data)).load()
    except Exception as exc:
        raise InputError(f"DeepLabCut H5: cannot decode the {what} labels ({exc})", path) from None


def read_dlc_h5(path: Path | str, fps: float | None, threshold: float = 0.0, individual: str | None = None,
                camera: str | None = None, key: str = "df_with_missing") -> Keypoints2D:
    path = Path(path)
    fh = _open_h5(path)
    with fh:
        if key not in fh:
            raise InputError(f"no '{key}' table (keys: {', '.join(fh.keys())}); not a DeepLabCut H5?", path)
        group = fh[key]
        if "table" not in group:
            raise InputError(f"'{key}' is not a pandas table-format frame (only format='table', as DeepLabCut writes, is read)", path)
        table = group["table"]
        fields = table.dtype.names or ()
        blocks = sorted((f for f in fields if f.startswith("values_block_")), key=lambda f: int(f.rsplit("_", 1)[1]))
        if "index" not in fields or not blocks:
            raise InputError(f"'{key}/table' has fields {fields}, expected index and values_block_N", path)
        data = table[()]
        labels: list[tuple[str, ...]] = []
        parts = []
        for b in blocks:
            kind = table.attrs.get(f"{b}_kind")
            if kind is None:
                raise InputError(f"'{key}/table' lacks the {b}_kind column labels", path)
            cols = [tuple(str(x) for x in c) for c in _unpickle_attr(kind, path, b)]
            vals = np.asarray(data[b], dtype=float).reshape(len(data), -1)
            if vals.shape[1] != len(cols):
                raise InputError(f"{b}: {vals.shape[1]} values per row for {len(cols)} labels", path)
            labels += cols
            parts.append(vals)
        values = np.concatenate(parts, axis=1)
        order_attr = group.attrs.get("non_index_axes")
        if order_attr is not None:  # the frame's own column order (blocks may be grouped by dtype)
            axes = _unpickle_attr(order_attr, path, "column")
            wanted = [tuple(str(x) for x in c) for c in axes[0][1]] if axes else labels
            pos = {c: i for i, c in enumerate(labels)}
            if sorted(wanted) == sorted(labels):
                values = values[:, [pos[c] for c in wanted]]
                labels = wanted
        frames = np.asarray(data["index"], dtype=float)
    if not labels or len(labels[0]) not in (3, 4):
        raise InputError(f"column labels have {len(labels[0]) if labels else 0} levels, expected 3 or 4", path)
    names, cols = _group_columns(labels, path, individual)
    xy, conf = _assemble(values, names, cols)
    return _finish(path, frames, names, xy, conf, fps, threshold, "dlc-h5", camera, {"scorer": labels[0][0]})


def _strings(ds) -> list[str]:
    return [v.decode() if isinstance(v, bytes) else str(v) for v in np.asarray(ds[()]).ravel()]


def read_sleap_h5(path: Path | str, fps: float | None, threshold: float = 0.0, track: str | None = None,
                  camera: str | None = None) -> Keypoints2D:
    path = Path(path)
    fh = _open_h5(path)
    with fh:
        for need in ("tracks", "node_names"):
            if need not in fh:
                raise InputError(f"no '{need}' dataset: not a SLEAP analysis file (keys: {', '.join(fh.keys())})", path)
        nodes = _strings(fh["node_names"])
        tracks = np.asarray(fh["tracks"][()], dtype=float)
        scores = np.asarray(fh["point_scores"][()], dtype=float) if "point_scores" in fh else None
        track_names = _strings(fh["track_names"]) if "track_names" in fh else []
    n_nodes = len(nodes)
    if tracks.ndim != 4:
        raise InputError(f"'tracks' has shape {tracks.shape}, expected 4 axes", path)
    if tracks.shape[1] == 2 and tracks.shape[2] == n_nodes:  # (tracks, 2, nodes, frames): SLEAP's own layout
        xy_all = np.transpose(tracks, (3, 0, 2, 1))  # (frames, tracks, nodes, 2)
        sc = None if scores is None else np.transpose(scores, (2, 0, 1))  # (frames, tracks, nodes)
    elif tracks.shape[2] == 2 and tracks.shape[1] == n_nodes:  # (frames, nodes, 2, tracks): transposed copy
        xy_all = np.transpose(tracks, (0, 3, 1, 2))
        sc = None if scores is None else np.transpose(scores, (0, 2, 1))
    else:
        raise InputError(f"'tracks' shape {tracks.shape} does not fit {n_nodes} nodes", path)
    n_frames, n_tracks = xy_all.shape[:2]
    if not track_names or len(track_names) != n_tracks:
        track_names = [f"track_{i}" for i in range(n_tracks)]
    if track is not None:
        if track not in track_names:
            raise InputError(f"no track '{track}' (have: {', '.join(track_names)})", path)
        chosen = [track_names.index(track)]
    else:
        chosen = list(range(n_tracks))
    names = [n if (track is not None or n_tracks == 1) else f"{track_names[i]}/{n}" for i in chosen for n in nodes]
    xy = xy_all[:, chosen].reshape(n_frames, len(chosen) * n_nodes, 2)
    if sc is None:
        conf = np.where(np.isfinite(xy).all(axis=-1), 1.0, 0.0)
    else:
        conf = sc[:, chosen].reshape(n_frames, len(chosen) * n_nodes)
    return _finish(path, np.arange(n_frames), names, xy, conf, fps, threshold, "sleap-h5", camera)


def read_plain_csv(path: Path | str, fps: float | None = None, threshold: float = 0.0, camera: str | None = None) -> Keypoints2D:
    """Plain CSV; a ``time_s`` column gives the times (then ``fps`` is not needed)."""
    path = Path(path)
    rows = _read_csv_rows(path)
    header = [h.strip() for h in rows[0]]
    if "frame" not in header:
        raise InputError(f"plain keypoint CSV needs a 'frame' column (header: {', '.join(header[:6])}...)", path)
    names: list[str] = []
    for h in header:
        if h.endswith("_x") and f"{h[:-2]}_y" in header:
            names.append(h[:-2])
    if not names:
        raise InputError("no NAME_x, NAME_y column pairs", path)
    body = rows[1:]
    if not body:
        raise InputError("header but no rows", path)
    col = {h: i for i, h in enumerate(header)}
    values = number_cells(body, len(header), path, first_row=2, column_label=lambda i: f"'{header[i]}'")
    frames = values[:, col["frame"]]
    if not np.isfinite(frames).all():
        raise InputError("empty or non-numeric 'frame' cells", path)
    xy = np.stack([np.stack([values[:, col[f"{n}_x"]], values[:, col[f"{n}_y"]]], -1) for n in names], axis=1)
    conf = np.stack([values[:, col[f"{n}_confidence"]] if f"{n}_confidence" in col else np.ones(len(body)) for n in names], axis=1)
    if fps is None and "time_s" in col:
        t = values[:, col["time_s"]]
        if len(t) > 1 and np.all(np.isfinite(t)) and np.all(np.diff(t) > 0) and np.all(np.diff(frames) > 0):
            fps = float(np.median(np.diff(frames) / np.diff(t)))
        elif len(t) == 1:
            fps = 1.0
    return _finish(path, frames, names, xy, conf, fps, threshold, "csv", camera)


def write_plain_csv(kp: Keypoints2D, path: Path | str, fps: float | None = None) -> None:
    """Write ``kp`` as plain CSV (frame numbers from t x fps, default the provenance's fps),
    atomically."""
    path = Path(path)
    rate = fps or kp.provenance.get("fps")
    frames = np.rint(kp.t * rate).astype(int) if rate else np.arange(kp.num_frames)
    header = ["frame", "time_s"] + [f"{n}_{c}" for n in kp.names for c in ("x", "y", "confidence")]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for k in range(kp.num_frames):
        row = [str(frames[k]), f"{kp.t[k]:.6f}"]
        for j in range(len(kp.names)):
            x, y = kp.xy[k, j]
            if np.isfinite(x) and np.isfinite(y):
                row += [f"{x:.4f}", f"{y:.4f}", f"{kp.confidence[k, j]:.4f}"]
            else:
                row += ["", "", "0"]
        w.writerow(row)
    write_text_atomic(path, buf.getvalue())


def detect_format(path: Path) -> str:
    """Guess the format from the suffix and the first bytes/keys."""
    suffix = path.suffix.lower()
    if suffix in (".h5", ".hdf5", ".slp.h5", ".analysis.h5"):
        import h5py

        try:
            with h5py.File(path, "r") as fh:
                if "tracks" in fh and "node_names" in fh:
                    return "sleap-h5"
                return "dlc-h5"
        except OSError as exc:
            raise InputError(f"not a readable HDF5 file ({exc})", path) from None
    if suffix == ".csv":
        first = _read_csv_rows(path)[0]
        return "dlc-csv" if first and first[0].strip().lower() == "scorer" else "csv"
    raise InputError(f"unknown keypoint file type '{suffix}' (known: .csv, .h5)", path)


def read_keypoints(path: Path | str, fps: float | None = None, threshold: float = 0.0, fmt: str | None = None,
                   individual: str | None = None, camera: str | None = None) -> Keypoints2D:
    """Read any supported keypoint file; ``fmt`` overrides the guess (one of ``FORMATS``)."""
    path = Path(path)
    if not path.exists():
        raise InputError("file not found", path)
    fmt = fmt or detect_format(path)
    if fmt == "dlc-csv":
        return read_dlc_csv(path, fps, threshold, individual, camera)
    if fmt == "dlc-h5":
        return read_dlc_h5(path, fps, threshold, individual, camera)
    if fmt == "sleap-h5":
        return read_sleap_h5(path, fps, threshold, individual, camera)
    if fmt == "csv":
        return read_plain_csv(path, fps, threshold, camera)
    raise InputError(f"unknown keypoint format '{fmt}' (known: {', '.join(FORMATS)})")


def _open_h5(path: Path):
    """The HDF5 file at ``path``, open for reading, or InputError."""
    import h5py

    if not path.exists():
        raise InputError("file not found", path)
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise InputError(f"not a readable HDF5 file ({exc})", path) from None

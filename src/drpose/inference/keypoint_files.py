"""Readers of users' keypoint files: detector JSON (COCO results, COCO annotations, keypoint dicts) and
``.npy`` / ``.npz`` arrays, to :class:`~drpose.inference.keypoints.Keypoints2D` (formats: docs/keypoints.md)."""

from __future__ import annotations

import json
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drpose.geometry.skeleton import JOINT_NAMES, NUM_JOINTS
from drpose.inference.blazepose import BLAZEPOSE33_NAMES, blazepose33_to_h36m17
from drpose.inference.keypoints import Intrinsics, Keypoints2D
from drpose.inference.layouts import COCO17_NAMES, LAYOUT_ALIASES, LAYOUT_JOINTS, LAYOUTS, coco17_to_h36m17

_COCO_FLAT = NUM_JOINTS * 3  # a COCO "keypoints" list: [x1, y1, v1, ..., x17, y17, v17]
_NPZ_KEYS = ("keypoints", "width", "height", "layout", "frame_ids", "focal_length", "center")


@dataclass
class _RawKeypoints:
    """What a file holds, before layout resolution and conversion."""

    points: np.ndarray  # (N, 17, 2 or 3) in the file's joint order
    frame_ids: list[Any]
    declared_layout: str | None = None  # an explicit ``layout`` entry in the file
    encoding_layout: str | None = None  # implied by the format (COCO keypoint lists are COCO-17)
    sizes: list[tuple[str, str, Any]] = field(default_factory=list)  # (where, "width"/"height", value)
    intrinsics: Intrinsics | None = None


def load_keypoints(
    path: str | Path, layout: str = "auto", width: int | None = None, height: int | None = None
) -> Keypoints2D:
    """Read one person's 2D keypoints from a detector JSON or a ``.npy`` / ``.npz`` array file.

    ``layout``: ``"coco17"``, ``"h36m17"``, ``"blazepose33"`` or ``"auto"`` (from the file's ``layout`` entry,
    else COCO-17 for COCO-format keypoint lists and BlazePose-33 for 33-joint arrays; 17-joint arrays must
    say). The image size comes from the file or the arguments. Formats, person selection and NaN rules: docs/keypoints.md.
    """
    path = Path(path)
    if layout != "auto" and layout not in LAYOUTS:
        raise ValueError(f"unknown layout '{layout}'; expected one of {('auto',) + LAYOUTS}")
    if not path.is_file():
        raise FileNotFoundError(f"keypoint file not found: {path}")
    suffix = path.suffix.lower()
    if suffix == ".json":
        raw = _read_json(path)
    elif suffix in (".npy", ".npz"):
        raw = _read_array_file(path)
    else:
        raise ValueError(f"keypoint file {path}: unsupported extension '{path.suffix}'; expected .json, .npy or .npz")
    resolved = _resolve_layout(path, layout, raw)
    w = _resolve_size(path, "width", width, raw.sizes)
    h = _resolve_size(path, "height", height, raw.sizes)
    xy, conf = _checked_points(path, raw, resolved)
    if resolved == "blazepose33":
        _not_normalised(path, xy, conf, w, h)
    if resolved in ("coco17", "blazepose33"):
        convert = coco17_to_h36m17 if resolved == "coco17" else blazepose33_to_h36m17
        with np.errstate(over="ignore", invalid="ignore"):
            xy, conf = convert(xy, conf)
        if not np.all(np.isfinite(xy)):  # derived joints of coordinates near the float limit overflow
            f, j = np.argwhere(~np.isfinite(xy).all(axis=-1))[0]
            raise ValueError(f"keypoint file {path}: frame {raw.frame_ids[f]!r}: joint {j} ({JOINT_NAMES[j]}) "
                             f"derived from {resolved} is not finite; expected pixel coordinates, found values near "
                             f"the float limit")
    return Keypoints2D(xy=xy, conf=conf, width=w, height=h, intrinsics=raw.intrinsics,
                       frame_ids=raw.frame_ids, source_layout=resolved)


def _layout_entry(path: Path, value: Any) -> str:
    if isinstance(value, np.ndarray) and value.size != 1:
        raise ValueError(f"keypoint file {path}: 'layout' must be one name, found an array of shape {value.shape}")
    name = str(value.item() if isinstance(value, np.ndarray) else value)
    if name not in LAYOUT_ALIASES:
        raise ValueError(f"keypoint file {path}: unknown 'layout' entry '{name}'; expected one of {LAYOUTS}")
    return LAYOUT_ALIASES[name]


def _resolve_layout(path: Path, requested: str, raw: _RawKeypoints) -> str:
    joints = raw.points.shape[1]
    if requested != "auto":
        if raw.declared_layout is not None and raw.declared_layout != requested:
            raise ValueError(f"keypoint file {path} declares layout '{raw.declared_layout}' "
                             f"but layout='{requested}' was asked for")
        layout: str | None = requested
    else:
        layout = raw.declared_layout or raw.encoding_layout or ("blazepose33" if joints == 33 else None)
    if layout is not None and LAYOUT_JOINTS[layout] != joints:
        raise ValueError(f"keypoint file {path} has {joints} joints per frame, but layout '{layout}' has "
                         f"{LAYOUT_JOINTS[layout]}; give a layout of {joints} joints "
                         f"({', '.join(k for k, n in LAYOUT_JOINTS.items() if n == joints)})")
    if layout is None:
        raise ValueError(f"keypoint file {path}: cannot tell the joint layout; 17-joint arrays may be COCO-17 "
                         f"or H36M-17: pass layout='coco17' or layout='h36m17' (or store a 'layout' entry)")
    return layout


def _finite(v: numbers.Real) -> bool:
    """A finite number, also for Python ints beyond float64/int64 (JSON allows any integer)."""
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _resolve_size(path: Path, name: str, argument: Any, sizes: list[tuple[str, str, Any]]) -> int:
    found = [(where, v) for where, key, v in sizes if key == name]
    if argument is not None:
        found.append((f"the {name} argument", argument))
    if not found:
        raise ValueError(f"keypoint file {path}: image {name} is unknown; it is neither in the file "
                         f"nor given as the {name}= argument")
    values = []
    for where, v in found:
        v = v.item() if isinstance(v, np.ndarray) and v.size == 1 else v
        ok = isinstance(v, numbers.Real) and not isinstance(v, bool) and _finite(v) and v > 0 and v == int(v)
        if not ok:
            raise ValueError(f"keypoint file {path}: {name} from {where} must be a positive integer, found {v!r}")
        values.append(int(v))
    if len(set(values)) > 1:
        first: dict[int, str] = {}
        for (where, _), v in zip(found, values):
            first.setdefault(v, where)  # one source per distinct value keeps the message short
        listed = ", ".join(f"{v} (from {where})" for v, where in first.items())
        raise ValueError(f"keypoint file {path}: conflicting image {name}s: {listed}")
    return values[0]


def _checked_points(path: Path, raw: _RawKeypoints, layout: str) -> tuple[np.ndarray, np.ndarray]:
    """Split (N, 17, 2|3) into xy and conf; NaN only where the joint is marked missing (conf 0 or NaN)."""
    pts = raw.points
    if len(pts) == 0:
        raise ValueError(f"keypoint file {path} holds no frames")
    xy = pts[..., :2].copy()
    conf = pts[..., 2].copy() if pts.shape[-1] == 3 else np.ones(pts.shape[:2])
    marked_missing = np.isnan(conf) | (conf == 0)
    if np.any(np.isinf(conf)):
        f, j = np.argwhere(np.isinf(conf))[0]
        raise ValueError(f"keypoint file {path}: frame {raw.frame_ids[f]!r}, joint {_joint_name(layout, j)}: "
                         f"infinite confidence")
    bad = ~np.all(np.isfinite(xy), axis=-1) & ~marked_missing  # (N, 17)
    if bad.any():
        f, j = np.argwhere(bad)[0]
        raise ValueError(
            f"keypoint file {path}: frame {raw.frame_ids[f]!r}, joint {_joint_name(layout, j)} has coordinates "
            f"{xy[f, j].tolist()} with confidence {conf[f, j]:g} ({int(bad.sum())} such joints); "
            f"NaN coordinates are allowed only for joints marked missing with confidence 0"
        )
    xy[marked_missing] = 0.0
    conf[marked_missing] = 0.0
    return xy, conf


def _joint_name(layout: str, j: int) -> str:
    names = {"coco17": COCO17_NAMES, "blazepose33": BLAZEPOSE33_NAMES}.get(layout, JOINT_NAMES)
    return f"{j} ({names[j]})"


def _not_normalised(path: Path, xy: np.ndarray, conf: np.ndarray, width: int, height: int) -> None:
    """BlazePose landmarks are pixels here: MediaPipe's own ``landmark.x`` / ``.y`` are fractions of the image."""
    given = xy[conf > 0]
    if len(given) and width > 2 and height > 2 and np.all((given >= -0.5) & (given <= 1.5)):
        raise ValueError(f"keypoint file {path}: every BlazePose coordinate lies between -0.5 and 1.5, in a "
                         f"{width}x{height} image: they look like MediaPipe's normalised landmarks; store pixels "
                         f"(x * width, y * height)")


def _points_array(path: Path, value: Any, what: str) -> np.ndarray:
    """A (N, 17, 2|3) float array, with a message naming what was found otherwise."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"keypoint file {path}: {what} is not a numeric array ({err})") from err
    if arr.ndim != 3 or arr.shape[1] not in (NUM_JOINTS, 33) or arr.shape[2] not in (2, 3):
        raise ValueError(f"keypoint file {path}: {what} has shape {arr.shape}; expected (N, 17, 2) or "
                         f"(N, 17, 3) [x, y(, confidence)] with 17 joints in COCO-17 or H36M-17 order, or "
                         f"(N, 33, 2|3) in BlazePose-33 order")
    return arr


def _intrinsics(path: Path, focal: Any, center: Any) -> Intrinsics:
    try:
        f = np.asarray(focal, dtype=np.float64).reshape(-1)
        c = np.asarray(center, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError, OverflowError) as err:
        raise ValueError(f"keypoint file {path}: intrinsics need 'focal_length' (one or two positive numbers) "
                         f"and 'center' (two numbers), found {focal!r:.60} and {center!r:.60}") from err
    if f.size == 1:
        f = np.repeat(f, 2)
    if f.size != 2 or c.size != 2 or not (np.all(np.isfinite(f)) and np.all(f > 0) and np.all(np.isfinite(c))):
        raise ValueError(f"keypoint file {path}: intrinsics need 'focal_length' (one or two positive numbers) "
                         f"and 'center' (two numbers), found {focal!r} and {center!r}")
    return Intrinsics(focal_length=(float(f[0]), float(f[1])), center=(float(c[0]), float(c[1])))


def _load_numpy(path: Path) -> np.ndarray | dict[str, np.ndarray]:
    """The array of a ``.npy``, or the arrays of a ``.npz``, refusing pickled objects."""
    try:
        loaded = np.load(path, allow_pickle=False)
        if isinstance(loaded, np.ndarray):
            return loaded
        with loaded:
            return {k: loaded[k] for k in loaded.files}
    except Exception as err:  # noqa: BLE001 - a damaged archive or header raises zip, zlib, EOF, token errors
        raise ValueError(f"keypoint file {path} holds pickled Python objects or is not a NumPy file ({err}); "
                         f"drpose reads plain arrays: keypoints (N, 17|33, 2|3) and optional {list(_NPZ_KEYS[1:])}"
                         ) from err


def _read_array_file(path: Path) -> _RawKeypoints:
    data = _load_numpy(path)
    if isinstance(data, np.ndarray):  # .npy
        arr = _points_array(path, data, "the array")
        return _RawKeypoints(points=arr, frame_ids=list(range(len(arr))))
    if len(data) == 1 and next(iter(data)) not in _NPZ_KEYS:  # np.savez(path, array): the one array
        data = {"keypoints": next(iter(data.values()))}
    if "keypoints" not in data or set(data) - set(_NPZ_KEYS):
        raise ValueError(f"keypoint file {path} has arrays {sorted(data)}; expected 'keypoints' (N, 17|33, 2|3) "
                         f"and optionally {list(_NPZ_KEYS[1:])}")
    arr = _points_array(path, data["keypoints"], "'keypoints'")
    raw = _RawKeypoints(points=arr, frame_ids=list(range(len(arr))))
    if "frame_ids" in data:
        raw.frame_ids = _frame_ids(path, data["frame_ids"].tolist(), len(arr))
    if "layout" in data:
        raw.declared_layout = _layout_entry(path, data["layout"])
    raw.sizes = [("the file", k, data[k]) for k in ("width", "height") if k in data]
    if ("focal_length" in data) != ("center" in data):
        raise ValueError(f"keypoint file {path}: intrinsics need both 'focal_length' and 'center'")
    if "focal_length" in data:
        raw.intrinsics = _intrinsics(path, data["focal_length"], data["center"])
    return raw


def _frame_ids(path: Path, ids: Any, n: int) -> list[Any]:
    if not isinstance(ids, list) or len(ids) != n:
        raise ValueError(f"keypoint file {path}: 'frame_ids' must list one id per frame ({n}), found {ids!r:.80}")
    return ids


def _read_json(path: Path) -> _RawKeypoints:
    try:
        data = json.loads(path.read_bytes())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as err:
        raise ValueError(f"keypoint file {path} is not valid JSON: {err}") from err
    if isinstance(data, list):
        return _from_records(path, data, images=None)
    if not isinstance(data, dict) or not ({"annotations", "keypoints"} & set(data)):
        found = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise ValueError(f"keypoint file {path}: expected a list of person records, a dict with 'annotations' "
                         f"(and 'images'), or a dict with 'width', 'height', 'keypoints'; found {found}")
    if "annotations" in data:
        raw = _from_records(path, data["annotations"], images=data.get("images"))
    else:
        raw = _from_keypoint_dict(path, data)
    raw.sizes += [("the file", k, data[k]) for k in ("width", "height") if k in data]
    if "layout" in data:
        raw.declared_layout = _layout_entry(path, data["layout"])
    if "intrinsics" in data:
        intr = data["intrinsics"]
        if not isinstance(intr, dict) or not {"focal_length", "center"} <= set(intr):
            raise ValueError(f"keypoint file {path}: 'intrinsics' must be {{'focal_length': ..., 'center': "
                             f"[cx, cy]}}, found {intr!r}")
        raw.intrinsics = _intrinsics(path, intr["focal_length"], intr["center"])
    return raw


def _from_keypoint_dict(path: Path, data: dict[str, Any]) -> _RawKeypoints:
    """``{"width", "height", "keypoints": (N, 17, 2|3) or N COCO lists of 51 values, "frame_ids"?}``."""
    kps = data["keypoints"]
    coco_lists = bool(kps) and isinstance(kps, list) and all(
        isinstance(k, list) and len(k) == _COCO_FLAT and not isinstance(k[0], list) for k in kps)
    arr = _coco_flat_lists(path, kps, "'keypoints'") if coco_lists else _points_array(path, kps, "'keypoints'")
    ids = _frame_ids(path, data["frame_ids"], len(arr)) if "frame_ids" in data else list(range(len(arr)))
    return _RawKeypoints(points=arr, frame_ids=ids, encoding_layout="coco17" if coco_lists else None)


def _coco_flat_lists(path: Path, lists: list[Any], what: str) -> np.ndarray:
    """COCO ``[x1, y1, v1, ...]`` lists to (N, 17, 3) with confidence in the third channel.

    The third value is a detector score, or COCO's visibility flag (0 unlabelled, 1 occluded, 2 visible)
    when every value in the file is 0, 1 or 2: then confidence is 1 for labelled joints, 0 otherwise.
    """
    try:
        arr = np.asarray(lists, dtype=np.float64).reshape(len(lists), NUM_JOINTS, 3)  # (N, 17, 3)
    except (TypeError, ValueError) as err:
        raise ValueError(f"keypoint file {path}: {what} must hold numbers only ({err})") from err
    v = arr[..., 2]
    if np.all(np.isin(v, (0.0, 1.0, 2.0))):
        arr[..., 2] = (v > 0).astype(np.float64)
    return arr


def _from_records(path: Path, records: Any, images: Any) -> _RawKeypoints:
    """Person records ``{"keypoints": 51 values, "image_id" | "frame", "score"?}``; best score per frame."""
    if not isinstance(records, list) or not records:
        raise ValueError(f"keypoint file {path}: expected a non-empty list of person records, found {records!r:.60}")
    frames, flat = [], []
    for i, rec in enumerate(records):
        kp = rec.get("keypoints") if isinstance(rec, dict) else None
        if not isinstance(kp, list) or len(kp) != _COCO_FLAT:
            found = f"{len(kp)} values" if isinstance(kp, list) else repr(kp)[:60]
            raise ValueError(f"keypoint file {path}: record {i}: 'keypoints' must be a flat list of 51 values "
                             f"(17 joints x [x, y, v]), found {found}")
        frame = rec.get("image_id", rec.get("frame"))
        if frame is not None and (isinstance(frame, bool) or not isinstance(frame, (numbers.Integral, str))):
            raise ValueError(f"keypoint file {path}: record {i}: the frame id must be an integer or a string, "
                             f"found {frame!r}")
        frames.append(frame)
        flat.append(kp)
    has_frame = [f is not None for f in frames]
    if any(has_frame) and not all(has_frame):
        raise ValueError(f"keypoint file {path}: record {has_frame.index(False)} has no 'image_id' or 'frame' "
                         f"while other records do")
    if not any(has_frame):
        frames = list(range(len(records)))  # one record per frame, in file order
    arr = _coco_flat_lists(path, flat, "the records' 'keypoints'")  # (people, 17, 3)
    scores = []
    for i, (rec, a) in enumerate(zip(records, arr)):
        s = rec.get("score", float(np.nanmean(a[:, 2])) if not np.all(np.isnan(a[:, 2])) else 0.0)
        if isinstance(s, bool) or not isinstance(s, numbers.Real) or not _finite(s):
            raise ValueError(f"keypoint file {path}: record {i}: 'score' must be a finite number, found {s!r}")
        scores.append(float(s))
    sizes: list[tuple[str, str, Any]] = []
    ids = _image_ids(path, images, sizes) if images is not None else list(dict.fromkeys(frames))
    if all(isinstance(i, numbers.Integral) and not isinstance(i, bool) for i in ids):
        ids = sorted(ids)  # numeric frame ids: time order; otherwise order of first appearance
    row = {i: r for r, i in enumerate(ids)}
    unknown = [f for f in dict.fromkeys(frames) if f not in row]
    if unknown:
        raise ValueError(f"keypoint file {path}: annotations refer to image ids {unknown[:5]} not in 'images'")
    points = np.full((len(ids), NUM_JOINTS, 3), np.nan)
    points[..., 2] = 0.0  # frames without a person: every joint missing
    best = np.full(len(ids), -np.inf)
    for f, a, s in zip(frames, arr, scores):
        if s > best[row[f]]:  # several people in a frame: keep the highest-scoring one
            best[row[f]], points[row[f]] = s, a
    return _RawKeypoints(points=points, frame_ids=ids, encoding_layout="coco17", sizes=sizes)


def _image_ids(path: Path, images: Any, sizes: list[tuple[str, str, Any]]) -> list[Any]:
    """Ids of a COCO ``images`` list; their width/height go into ``sizes``."""
    if not isinstance(images, list) or not all(isinstance(im, dict) and "id" in im for im in images):
        raise ValueError(f"keypoint file {path}: 'images' must be a list of dicts with an 'id'")
    ids = [im["id"] for im in images]
    bad = [i for i in ids if isinstance(i, bool) or not isinstance(i, (numbers.Integral, str))]
    if bad or len(set(ids)) != len(ids):
        found = f"ids {bad[:3]!r}" if bad else "repeated ids"
        raise ValueError(f"keypoint file {path}: 'images' ids must be unique integers or strings, found {found}")
    for im in images:
        sizes += [(f"image {im['id']!r}", k, im[k]) for k in ("width", "height") if k in im]
    return ids

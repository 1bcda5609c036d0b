"""Policy files: ``<name>.npz`` (arrays) + ``<name>.json`` (metadata), no pickle.

The npz layout is that of the published MC-PILCO ``policy_1_5NM`` files (baselines.md D.8), so files are
interchangeable: ``log_lengthscales (6,)``, ``centers (Nb, 6)``, ``linear_weights (Nb,)``, features
[q1', q2', cos q1, cos q2, sin q1, sin q2]. The json (optional when loading a foreign npz) records the policy form,
u_M, the features, the training command, seed, wall time, interaction seconds and the git commit.
"""

from __future__ import annotations

import io as _io
import json
from pathlib import Path
from typing import Any

import numpy as np

from simulator.errors import (
    PolicyFileError,
)
from simulator.trajectory import write_atomic

POLICY_FORM = "sum_of_gaussians_with_angles"
FEATURES = ["dq1", "dq2", "cos q1", "cos q2", "sin q1", "sin q2"]
KEYS = ("log_lengthscales", "centers", "linear_weights")
#: the optional balance head (controllers.mcpilco.policy.sum_of_gaussians): both or neither, each of shape (4,); defined here, not in
#: policy.py, so that reading a policy file does not import the compiled kernels (numba)
HEAD_KEYS = ("balance_gain", "balance_log_width")
POLICY_FORM_HEAD = POLICY_FORM + "+balance_head"


def validate_arrays(arrays: dict[str, np.ndarray], source: str = "policy") -> dict[str, np.ndarray]:
    """Check keys, shapes and finiteness; returns float64 copies. Raises :class:`PolicyFileError` (one line)."""
    missing = [k for k in KEYS if k not in arrays]
    if missing:
        raise PolicyFileError(f"{source}: missing key(s) {', '.join(missing)} (need {', '.join(KEYS)})")
    for k in KEYS:
        kind = np.asarray(arrays[k]).dtype.kind
        if kind == "c":
            raise PolicyFileError(f"{source}: {k} has complex values (a policy is real)")
        if kind not in "biuf":
            raise PolicyFileError(f"{source}: {k} is not numeric (dtype {np.asarray(arrays[k]).dtype})")
    out = {k: np.array(arrays[k], dtype=float) for k in KEYS}
    ll, c, w = out["log_lengthscales"], out["centers"], out["linear_weights"]
    if ll.shape != (6,):
        raise PolicyFileError(f"{source}: log_lengthscales has shape {ll.shape}, expected (6,)")
    if c.ndim != 2 or c.shape[1] != 6 or c.shape[0] < 1:
        raise PolicyFileError(f"{source}: centers has shape {c.shape}, expected (Nb, 6)")
    if w.shape != (c.shape[0],):
        raise PolicyFileError(f"{source}: linear_weights has shape {w.shape}, expected ({c.shape[0]},)")
    present = [k for k in HEAD_KEYS if k in arrays]
    if present and len(present) != len(HEAD_KEYS):
        missing_head = [k for k in HEAD_KEYS if k not in arrays]
        raise PolicyFileError(f"{source}: balance head incomplete: has {present[0]} but not {missing_head[0]}")
    for k in present:
        v = np.asarray(arrays[k])
        if v.dtype.kind not in "biuf":
            raise PolicyFileError(f"{source}: {k} is not real numeric (dtype {v.dtype})")
        if v.shape != (4,):
            raise PolicyFileError(f"{source}: {k} has shape {v.shape}, expected (4,)")
        out[k] = np.array(v, dtype=float)
    for k, v in out.items():
        if not np.isfinite(v).all():
            raise PolicyFileError(f"{source}: {k} has non-finite values")
    return out


def save_policy(path: str | Path, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> None:
    """Write ``path`` (.npz, deterministic bytes) and the json beside it (same stem)."""
    path = Path(path)
    arrays = validate_arrays(arrays, str(path))
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = _io.BytesIO()
    np.savez(buf, **arrays)
    write_atomic(path, _fixed_zip_times(buf.getvalue()))
    form = POLICY_FORM_HEAD if HEAD_KEYS[0] in arrays else POLICY_FORM
    info = {"policy_form": form, "features": FEATURES, "n_basis": int(arrays["centers"].shape[0]), **meta}
    write_atomic(path.with_suffix(".json"), json.dumps(info, indent=2, sort_keys=False) + "\n")


def _fixed_zip_times(data: bytes) -> bytes:
    """Rewrite the zip members with a fixed timestamp so equal arrays give equal file bytes."""
    import zipfile

    src = zipfile.ZipFile(_io.BytesIO(data))
    out = _io.BytesIO()
    with zipfile.ZipFile(out, "w", compression=zipfile.ZIP_STORED) as dst:
        for name in sorted(src.namelist()):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            dst.writestr(info, src.read(name))
    return out.getvalue()


def load_policy(path: str | Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a policy npz (+ its json if present) -> (validated arrays, metadata or {})."""
    path = Path(path)
    if not path.is_file():
        raise PolicyFileError(f"policy file '{path}' does not exist")
    if path.stat().st_size == 0:
        raise PolicyFileError(f"policy file '{path}' is empty")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as err:  # noqa: BLE001 - zipfile, EOF, format and pickle errors of a damaged file alike
        text = f"{type(err).__name__}: {err}".splitlines()[0]
        raise PolicyFileError(f"policy file '{path}' is not a readable npz, truncated or damaged? ({text})") from None
    arrays = validate_arrays(arrays, str(path))
    meta: dict[str, Any] = {}
    js = path.with_suffix(".json")
    if js.is_file():
        try:
            meta = json.loads(js.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise PolicyFileError(f"policy metadata '{js}' is not valid json: {str(err).splitlines()[0]}") from None
        if not isinstance(meta, dict):
            raise PolicyFileError(f"policy metadata '{js}' must be a json object, got a {type(meta).__name__}")
        nb = meta.get("n_basis")
        if nb is not None and (isinstance(nb, bool) or not isinstance(nb, int)):
            raise PolicyFileError(f"{js}: n_basis must be an integer, got {nb!r}")
        if nb is not None and nb != arrays["centers"].shape[0]:
            raise PolicyFileError(f"{js}: n_basis {nb} does not match centers {arrays['centers'].shape}")
        u_max = meta.get("u_max")
        if u_max is not None and (isinstance(u_max, bool) or not isinstance(u_max, (int, float))
                                  or not np.isfinite(u_max) or u_max <= 0):
            raise PolicyFileError(f"{js}: u_max must be a positive number, got {u_max!r}")
    return arrays, meta

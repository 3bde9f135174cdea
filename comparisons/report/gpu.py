"""GPU throughput rows from the GPU check's JSON (`scripts/gpu_check.sh --out DIR` writes one).

The reader is lenient about layout, strict about content: every JSON object anywhere in the
file that has a throughput figure (`mrays_per_s`) is one row; its device is the row's `device`
(or `gpu`), else the file's top-level `device` / `gpu` / `gpu_name`. Expected row keys:
`mesh`, `tracer` (or `backend`), `config` (or `traversal`), `rays`, `mrays_per_s`, and any
`ratio_*` keys (e.g. `ratio_to_optix`). A row without a device, or a file without rows, is a
ValueError naming the file: GPU figures are never shown unattributed.

The layout `scripts/gpu_check.py` writes is read first: top-level `device` and `available`,
`meshes.<mesh>.throughput` = {rays, optix_mrays, <traversal>: {mrays, ratio_to_optix}}.
"""
from __future__ import annotations

import json
from pathlib import Path

DEVICE_KEYS = ("device", "gpu", "gpu_name")


def _device_of(obj) -> str | None:
    if isinstance(obj, dict):
        for k in DEVICE_KEYS:
            v = obj.get(k)
            if isinstance(v, str) and v:
                return v
            if isinstance(v, dict) and isinstance(v.get("name"), str):
                return v["name"]
    return None


def _walk(obj, device, out):
    if isinstance(obj, dict):
        device = _device_of(obj) or device
        if isinstance(obj.get("mrays_per_s"), (int, float)):
            out.append((device, obj))
        for v in obj.values():
            _walk(v, device, out)
    elif isinstance(obj, list):
        for v in obj:
            _walk(v, device, out)


def load_gpu_rows(path) -> list[dict]:
    """Rows {device, mesh, tracer, config, rays, mrays_per_s, ratios{...}} from a GPU check JSON."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    if isinstance(doc, dict) and doc.get("available") is False:
        raise ValueError(f"{path}: the GPU check found no usable GPU ({doc.get('device')})")
    rows = _gpu_check_rows(doc, path)
    if rows:
        return rows
    found = []
    _walk(doc, _device_of(doc), found)
    if not found:
        raise ValueError(f"{path}: no throughput rows (objects with 'mrays_per_s')")
    rows = []
    for device, r in found:
        if not device:
            raise ValueError(f"{path}: a throughput row names no device ({', '.join(DEVICE_KEYS)})")
        rows.append({"device": device, "mesh": r.get("mesh"), "tracer": r.get("tracer", r.get("backend")),
                     "config": r.get("config", r.get("traversal")), "rays": r.get("rays"),
                     "mrays_per_s": float(r["mrays_per_s"]),
                     "ratios": {k: v for k, v in r.items() if k.startswith("ratio") and isinstance(v, (int, float))}})
    return rows


def _gpu_check_rows(doc, path) -> list[dict]:
    """Rows of scripts/gpu_check.py's layout (empty when the file has another layout)."""
    meshes = doc.get("meshes") if isinstance(doc, dict) else None
    if not isinstance(meshes, dict):
        return []
    device = _device_of(doc)
    rows = []
    for mesh, entry in meshes.items():
        tp = entry.get("throughput") if isinstance(entry, dict) else None
        if not isinstance(tp, dict) or "error" in tp:
            continue
        if not device:
            raise ValueError(f"{path}: a throughput row names no device ({', '.join(DEVICE_KEYS)})")
        if isinstance(tp.get("optix_mrays"), (int, float)):
            rows.append({"device": device, "mesh": mesh, "tracer": "Mitsuba cuda_ad_rgb (OptiX)", "config": None,
                         "rays": tp.get("rays"), "mrays_per_s": float(tp["optix_mrays"]), "ratios": {}})
        for trav, r in tp.items():
            if isinstance(r, dict) and isinstance(r.get("mrays"), (int, float)):
                rows.append({"device": device, "mesh": mesh, "tracer": "bbh CUDA", "config": trav,
                             "rays": tp.get("rays"), "mrays_per_s": float(r["mrays"]),
                             "ratios": {k: v for k, v in r.items() if k.startswith("ratio")
                                        and isinstance(v, (int, float))}})
    return rows

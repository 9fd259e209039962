"""Shared plumbing of the training commands: config files, seeds, devices, checkpoints."""

from __future__ import annotations

import argparse
import copy
import dataclasses
import hashlib
import json
import os
import random
import sys
import typing
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch
from safetensors.torch import load_file, save_file

import us_py
from us_train.policies.deng import DengConfig, DengPolicy, NormStats

#: Phantom seeds from here on are held-out evaluation patients, below it training ones: the
#: simulator's one boundary (``us_sim::phantom::EVALUATION_SEED_START``).
EVALUATION_SEED_START: int = us_py.EVALUATION_SEED_START

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

T = TypeVar("T")

#: File names inside a checkpoint directory.
WEIGHTS = "model.safetensors"
CONFIG = "config.json"
TRAIN_STATE = "train_state.safetensors"
TRAIN_META = "train_state.json"


def add_config_options(parser: argparse.ArgumentParser, cls: type) -> None:
    """``--config FILE`` and repeatable ``--set KEY=VALUE`` (dotted keys reach into nested
    tables, e.g. ``--set model.history_lag=4``) for a command whose config is ``cls``."""
    parser.add_argument("--config", help=f"TOML or JSON file of {cls.__name__} keys")
    parser.add_argument(
        "--set", dest="set", action="append", default=[], metavar="KEY=VALUE",
        help="override one key after the file and the options: a dotted key reaches into a "
        "nested table (model.history_lag=4); VALUE is a TOML value (3e-4, true, [1, 2], "
        "'text'; a bare word is a string); repeatable",
    )  # fmt: skip


def _parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value, or the text itself where it is none (a bare word)."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def apply_sets(cls: type | None, data: dict[str, Any], sets: list[str]) -> dict[str, Any]:
    """``data`` with each ``KEY=VALUE`` of ``sets`` applied; a dotted key walks nested tables,
    and where ``cls`` (the config dataclass, None for a plain table) has a model given as a
    preset name, it becomes that preset's table before a key of it is set."""
    data = copy.deepcopy(data)  # the caller's dict stays as it was
    fields = {f.name: f for f in dataclasses.fields(cls)} if cls is not None else {}
    hints = typing.get_type_hints(cls) if cls is not None else {}
    for item in sets:
        key, sep, text = item.partition("=")
        parts = key.strip().split(".")
        if not sep or not all(parts):
            raise ValueError(f"--set {item!r}: expected KEY=VALUE, e.g. model.history_lag=4")
        head = parts[0]
        # The model key (a preset name, a table of DengConfig fields, or a DengConfig); a
        # config without one reports the key as unknown (config_from_dict).
        if len(parts) > 1 and head in fields and (head == "model" or hints[head] is DengConfig):
            cur = data.get(head)
            if cur is None:
                default = fields[head].default
                cur = default if isinstance(default, str) else "compact"
            if isinstance(cur, str):
                data[head] = DengConfig.preset(cur).to_dict()
            elif isinstance(cur, DengConfig):
                data[head] = cur.to_dict()
        node = data
        for i, part in enumerate(parts[:-1]):
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ValueError(
                    f"--set {item!r}: {'.'.join(parts[: i + 1])} is {nxt!r}, not a table; "
                    "expected a dotted key through tables only"
                )
            node = nxt
        node[parts[-1]] = _parse_value(text.strip())
    return data


def load_config(
    cls: type[T],
    path: str | os.PathLike | None,
    overrides: dict | None = None,
    sets: list[str] | None = None,
) -> T:
    """Reads a dataclass config from TOML or JSON, then the command-line ``overrides`` (None:
    not given) and ``--set`` items; unknown keys are errors naming them."""
    data: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"config file {p} does not exist")
        if p.suffix == ".toml":
            data = tomllib.loads(p.read_text())
        elif p.suffix == ".json":
            data = json.loads(p.read_text())
        else:
            raise ValueError(f"config file {p}: expected a .toml or .json file")
    data.update({k: v for k, v in (overrides or {}).items() if v is not None})
    data = apply_sets(cls, data, sets or [])
    return config_from_dict(cls, data, origin=str(path or "<defaults>"))


def config_from_dict(cls: type[T], data: dict[str, Any], origin: str = "<dict>") -> T:
    """Builds dataclass ``cls`` from a dict, checking keys and coercing paths/lists."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ValueError(
            f"{origin}: unknown {cls.__name__} keys {unknown}; allowed keys: {sorted(fields)}"
        )
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for k, v in data.items():
        if hints.get(k) is DengConfig and isinstance(v, dict):
            v = DengConfig.from_dict(v)
        kwargs[k] = v
    return cls(**kwargs)


def to_toml(d: dict[str, Any]) -> str:
    """TOML of a two-level table of scalars and lists (enough for a sim config)."""

    def val(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):  # an inline table
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        return repr(v)

    parts = []
    for section, table in d.items():
        parts.append(f"[{section}]")
        parts += [f"{k} = {val(v)}" for k, v in table.items()]
        parts.append("")
    return "\n".join(parts)


def to_jsonable(obj: Any) -> Any:
    """Dataclasses, paths and numpy scalars -> plain JSON values."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {k: to_jsonable(v) for k, v in dataclasses.asdict(obj).items()}
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Writes ``obj`` as indented JSON, atomically (write then rename)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_suffix(p.suffix + ".tmp")
    tmp.write_text(json.dumps(to_jsonable(obj), indent=2) + "\n")
    tmp.replace(p)


def seed_everything(seed: int) -> None:
    """Seeds python, numpy and torch (CPU and CUDA)."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def pick_device(name: str = "auto") -> torch.device:
    """``auto`` -> CUDA when available, else CPU; otherwise the named device."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def prepare_run(num_threads: int, seed: int, device: str) -> torch.device:
    """A trainer's start: torch's intra-op threads (0 = torch's default), every seed, and the
    device ``device`` names (``pick_device``)."""
    if num_threads > 0:
        torch.set_num_threads(num_threads)
    seed_everything(seed)
    return pick_device(device)


def weights_hash(model: torch.nn.Module) -> str:
    """SHA-256 over the state dict (sorted names, raw float32/int bytes): identifies weights."""
    h = hashlib.sha256()
    for name, t in sorted(model.state_dict().items()):
        h.update(name.encode())
        h.update(t.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def save_model(out_dir: str | os.PathLike, model: DengPolicy, extra: dict | None = None) -> Path:
    """Writes ``model.safetensors`` + ``config.json`` (model config, stats, ``extra``)."""
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    save_file(state, str(d / (WEIGHTS + ".tmp")))
    (d / (WEIGHTS + ".tmp")).replace(d / WEIGHTS)
    meta = {
        "model": model.config.to_dict(),
        "stats": model.stats().to_dict(),
        "weights_sha256": weights_hash(model),
        "num_parameters": model.num_parameters(),
        **(extra or {}),
    }
    write_json(d / CONFIG, meta)
    return d


def load_model(ckpt_dir: str | os.PathLike, device: str | torch.device = "cpu") -> DengPolicy:
    """Loads a model saved by :func:`save_model` (in eval mode)."""
    d = Path(ckpt_dir)
    if not (d / WEIGHTS).is_file() or not (d / CONFIG).is_file():
        raise FileNotFoundError(f"{d} is not a checkpoint: expected {WEIGHTS} and {CONFIG} in it")
    meta = json.loads((d / CONFIG).read_text())
    model = DengPolicy(DengConfig.from_dict(meta["model"]), NormStats.from_dict(meta["stats"]))
    model.load_state_dict(load_file(str(d / WEIGHTS)))
    return model.to(device).eval()


def read_meta(ckpt_dir: str | os.PathLike) -> dict[str, Any]:
    """The ``config.json`` of a checkpoint."""
    return json.loads((Path(ckpt_dir) / CONFIG).read_text())


def save_train_state(
    out_dir: str | os.PathLike, optimizer: torch.optim.Optimizer, meta: dict[str, Any]
) -> None:
    """Optimizer moments and RNG states as safetensors, counters as JSON (no pickle)."""
    d = Path(out_dir)
    sd = optimizer.state_dict()
    tensors: dict[str, torch.Tensor] = {"rng.torch": torch.get_rng_state()}
    scalars: dict[str, Any] = {}
    for pid, st in sd["state"].items():
        for k, v in st.items():
            if torch.is_tensor(v):
                tensors[f"opt.{pid}.{k}"] = v.detach().cpu().contiguous()
            else:
                scalars[f"{pid}.{k}"] = v
    save_file(tensors, str(d / TRAIN_STATE))
    np_state = np.random.get_state()
    write_json(
        d / TRAIN_META,
        {
            **meta,
            "param_groups": sd["param_groups"],
            "opt_scalars": scalars,
            "rng_python": list(random.getstate()[1]),
            "rng_numpy": [np_state[1].tolist(), int(np_state[2])],
        },
    )


def load_train_state(
    ckpt_dir: str | os.PathLike, optimizer: torch.optim.Optimizer
) -> dict[str, Any]:
    """Restores what :func:`save_train_state` wrote; returns its JSON counters."""
    d = Path(ckpt_dir)
    if not (d / TRAIN_STATE).is_file():
        raise FileNotFoundError(f"cannot resume: {d / TRAIN_STATE} does not exist")
    tensors = load_file(str(d / TRAIN_STATE))
    meta = json.loads((d / TRAIN_META).read_text())
    state: dict[int, dict[str, Any]] = {}
    for key, v in tensors.items():
        if key.startswith("opt."):
            _, pid, k = key.split(".", 2)
            state.setdefault(int(pid), {})[k] = v
    for key, v in meta.pop("opt_scalars").items():
        pid, k = key.split(".", 1)
        state.setdefault(int(pid), {})[k] = v
    optimizer.load_state_dict({"state": state, "param_groups": meta.pop("param_groups")})
    torch.set_rng_state(tensors["rng.torch"])
    py = meta.pop("rng_python")
    random.setstate((3, tuple(py), None))
    keys, pos = meta.pop("rng_numpy")
    np.random.set_state(("MT19937", np.array(keys, dtype=np.uint32), pos, 0, 0.0))
    return meta

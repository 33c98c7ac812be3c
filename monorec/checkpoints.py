"""Loading and saving MonoRec checkpoints, safely.

Format (official and this project's): a dict ``{"arch", "epoch", "state_dict",
"optimizer", "monitor_best", "config"}``. State-dict keys may carry the
``module.`` prefix of ``DataParallel``.

Safety policy: every file is read with ``torch.load(weights_only=True)``, which
only rebuilds tensors and plain containers. A file that pickles anything else
(official checkpoints keep the trainer's ``ConfigParser`` object) loads only
if the caller names what it may contain (``allowed_globals``, e.g.
:data:`OFFICIAL_CONFIG_GLOBALS`) or passes ``trust=True``, which unpickles
arbitrary code and is only for files from a trusted source. Otherwise
:class:`UnsafeCheckpointError` names the file and the offending globals.
This project writes ``config`` as plain data, so its own files need neither.
An empty or cut-off file raises :class:`UnreadableCheckpointError` (a
``RuntimeError``, as torch's own for a damaged archive), never a bare EOFError.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Literal

import torch
from torch import nn

from base import atomic_path

Part = Literal["all", "depth", "mask"]
PART_PREFIX = {"depth": "depth_module.", "mask": "att_module."}  # state-dict prefixes of the two modules
RESNET_PREFIX = "_feature_extractor."
NONZERO_DIGITS = frozenset("123456789")


class UnsafeCheckpointError(pickle.UnpicklingError):
    """A checkpoint holds pickled objects that were not allowed."""


class UnreadableCheckpointError(RuntimeError):
    """A checkpoint file that is empty or ends early (a RuntimeError, like torch's for a damaged archive)."""


class OfficialConfig:
    """Inert stand-in for the official trainer's ``ConfigParser``.

    It keeps the pickled attributes as data (``_config`` is the JSON config)
    and runs no code on load.
    """

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)

    @property
    def config(self) -> dict:
        """The official JSON config the checkpoint carried (empty when it had none)."""
        return self.__dict__.get("_config", {})

    def __getitem__(self, key: str) -> Any:
        return self.config[key]


# What official checkpoints pickle besides tensors: the ConfigParser (under the
# module name it had in the training process), its argparse Namespace and paths.
OFFICIAL_CONFIG_GLOBALS = [
    (OfficialConfig, "utils.parse_config.ConfigParser"),
    (OfficialConfig, "parse_config.ConfigParser"),
    (argparse.Namespace, "argparse.Namespace"),
    (pathlib.PurePosixPath, "pathlib.PosixPath"),
    (pathlib.PurePosixPath, "pathlib._local.PosixPath"),  # Python >= 3.13 pickles this name
    (pathlib.PureWindowsPath, "pathlib.WindowsPath"),
]


def load_checkpoint(
    path: str | os.PathLike,
    *,
    allowed_globals: Iterable = (),
    trust: bool = False,
    map_location: str | torch.device = "cpu",
) -> dict:
    """Read a checkpoint file with the safety policy of this module.

    Args:
        path: The ``.pth`` file.
        allowed_globals: Classes/functions (or ``(obj, "module.Name")`` pairs)
            the file may contain besides tensors and containers.
        trust: Unpickle anything (only for files you trust).
        map_location: Where tensors go.

    Raises:
        UnsafeCheckpointError: the file holds a global that is not allowed.
        UnreadableCheckpointError: the file is empty or ends early.
    """
    allowed = list(allowed_globals)
    try:
        with torch.serialization.safe_globals(allowed):
            return torch.load(path, map_location=map_location, weights_only=True)
    except EOFError:  # torch.load of an empty or cut-off legacy pickle: no message of its own
        size = os.path.getsize(path)
        what = "the file is empty (0 bytes)" if size == 0 else f"the file ends early ({size} bytes): truncated?"
        raise UnreadableCheckpointError(f"not a readable checkpoint: {what}") from None  # callers name the path
    except pickle.UnpicklingError as error:
        if trust:
            return torch.load(path, map_location=map_location, weights_only=False)
        offending = _unsafe_globals(path, allowed)
        raise UnsafeCheckpointError(
            f"refusing to load {path}: it pickles {', '.join(offending) or 'objects'} which are not allowed. "
            "If the file is an official MonoRec checkpoint, pass allowed_globals=OFFICIAL_CONFIG_GLOBALS; "
            "otherwise allow the listed globals explicitly, or pass trust=True only if you trust the file. "
            f"(torch: {str(error).splitlines()[0]})"
        ) from error


def _unsafe_globals(path, allowed) -> list[str]:
    names = {entry[1] if isinstance(entry, tuple) else f"{entry.__module__}.{entry.__qualname__}" for entry in allowed}
    try:
        return [g for g in torch.serialization.get_unsafe_globals_in_checkpoint(path) if g not in names]
    except Exception:  # not a zip checkpoint: the torch message still says why
        return []


def state_dict_of(checkpoint: dict) -> dict[str, torch.Tensor]:
    """The model state dict of a checkpoint (or a bare state dict), with the
    official key filtering: a ``module.`` prefix is removed, a leading ``0.`` is
    removed and keys of other leading indices are dropped.
    """
    sd = checkpoint["state_dict"] if "state_dict" in checkpoint else checkpoint
    sd = {k[len("module.") :] if k.startswith("module.") else k: v for k, v in sd.items()}
    return {(k[2:] if k.startswith("0.") else k): v for k, v in sd.items() if k[:1] not in NONZERO_DIGITS}


@dataclass
class LoadReport:
    """State-dict keys the model expected but the checkpoint lacked, and the reverse."""

    missing_keys: list[str]
    unexpected_keys: list[str]


def load_into(
    model: nn.Module,
    source: str | os.PathLike | dict,
    *,
    part: Part = "all",
    strict: bool = True,
    allowed_globals: Iterable = (),
    trust: bool = False,
) -> LoadReport:
    """Load checkpoint weights into a :class:`monorec.MonoRecModel`.

    Args:
        model: The model.
        source: Checkpoint path, checkpoint dict or state dict.
        part: "all"; "depth" (only ``depth_module.*`` into ``model.depth_module``)
            or "mask" (only ``att_module.*`` into ``model.att_module``), the
            partial loads of the official training stages.
        strict: As ``load_state_dict``; the official constructor uses False.
        allowed_globals: See :func:`load_checkpoint`.
        trust: See :func:`load_checkpoint`.

    Returns:
        The missing and unexpected keys (relative to the loaded module).
    """
    checkpoint = (
        source if isinstance(source, dict) else load_checkpoint(source, allowed_globals=allowed_globals, trust=trust)
    )
    sd = state_dict_of(checkpoint)
    target = model
    if part != "all":
        prefix = PART_PREFIX[part]
        sd = {k[len(prefix) :]: v for k, v in sd.items() if k.startswith(prefix)}
        target = getattr(model, prefix[:-1])
    result = target.load_state_dict(sd, strict=strict)
    return LoadReport(list(result.missing_keys), list(result.unexpected_keys))


def save_checkpoint(
    path: str | os.PathLike,
    model: nn.Module,
    *,
    epoch: int = 0,
    optimizer: torch.optim.Optimizer | None = None,
    monitor_best: float = 0.0,
    config: dict | None = None,
    arch: str | None = None,
    extra: dict | None = None,
) -> Path:
    """Write a checkpoint in the official layout, loadable with ``weights_only=True``.

    ``config`` must be plain data (dict/list/str/number/bool/None), e.g.
    ``{"arch": {"type": "MonoRecModel", "args": {...}}, ...}`` as the official
    JSON configs; :func:`monorec.model.model_from_checkpoint` rebuilds the
    model from it. ``extra`` adds entries beside the official ones (the
    trainer's resume state). The file is written atomically
    (:func:`base.files.atomic_path`), so a crash leaves no half-written
    checkpoint.
    """
    _check_plain(config, "config")
    state = {
        "arch": arch or type(model).__name__,
        "epoch": int(epoch),
        "state_dict": model.state_dict(),
        "optimizer": optimizer.state_dict() if optimizer is not None else {},
        "monitor_best": float(monitor_best),
        "config": config,
        **(extra or {}),
    }
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        # Through a Python file, so a full disk raises OSError(ENOSPC) (a path gives torch's bare RuntimeError).
        torch.save(state, handle)
    return Path(path)


def _check_plain(value: Any, where: str) -> None:
    if value is None or isinstance(value, (str, int, float, bool)):
        return
    if isinstance(value, dict):
        for k, v in value.items():
            if not isinstance(k, (str, int)):
                raise TypeError(f"{where}: key {k!r} is not a str or int")
            _check_plain(v, f"{where}[{k!r}]")
        return
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_plain(v, f"{where}[{i}]")
        return
    raise TypeError(f"{where} is a {type(value).__name__}; checkpoints keep config as plain data only")


def model_arch_args(checkpoint: dict) -> dict:
    """``config["arch"]["args"]`` of a checkpoint (plain or official config), or {}."""
    config = checkpoint.get("config")
    config = config.config if isinstance(config, OfficialConfig) else config
    try:
        return dict(config["arch"]["args"]) if config["arch"]["type"] == "MonoRecModel" else {}
    except (KeyError, TypeError):
        return {}

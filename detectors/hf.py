"""Local-only loading of Hugging Face `transformers` models for the open-vocabulary back-ends.

A model is named by a directory in `save_pretrained` layout (config, weights, processor and
tokenizer files) or by a hub id that must already be in the local Hugging Face cache
(`HF_HUB_CACHE` / `HF_HOME`, default `~/.cache/huggingface/hub`). Nothing is ever
downloaded: every `from_pretrained` runs with `local_files_only=True`, so a missing model
is a one-line `DetectorError` that says what to download and where, never a hang on the
network. `HF_HUB_OFFLINE=1` is therefore always honoured.

`transformers` is imported here, lazily, so that the core install works without it.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from detectors.base import DetectorError

INSTALL_HINT = "pip install 'iw-perception[detectors]' (adds transformers and safetensors)"


@dataclass(frozen=True)
class ModelSpec:
    """What a back-end loads: its role, default hub id, accepted `model_type`s and loader."""

    role: str  # "owlv2" / "grounding-dino" / "sam": used in messages
    default_id: str
    model_types: tuple[str, ...]
    option: str  # the CLI option that names it, for messages ("--model" / "--sam-model")


@dataclass(frozen=True)
class LoadedModel:
    """A model in eval mode on its device, its processor and where both came from."""

    model: Any
    processor: Any
    path: Path
    model_type: str
    device: str


def require_transformers(role: str) -> Any:
    """Import `transformers` or raise a one-line DetectorError with the install command."""
    try:
        import transformers
    except ImportError as exc:
        raise DetectorError(f"the {role} detector needs transformers: {INSTALL_HINT}") from exc
    return transformers


def check_device(device: str) -> str:
    """`cpu` or `cuda[:N]`, refused with a one-line error when CUDA is absent."""
    import torch

    dev = (device or "cpu").strip().lower()
    if dev == "cpu":
        return dev
    if dev.startswith("cuda"):
        if not torch.cuda.is_available():
            raise DetectorError(f"--device {device}: CUDA is not available (use --device cpu)")
        return dev
    raise DetectorError(f"--device {device!r}: expected cpu or cuda")


def download_hint(spec: ModelSpec, name: str) -> str:
    """The sentence telling a user how to get `name` onto this machine."""
    repo = name if _looks_like_repo_id(name) else spec.default_id
    return (
        f"download it where there is internet (`hf download {repo}`, or "
        f"`from_pretrained('{repo}').save_pretrained(DIR)` for model and processor) and copy it "
        f"into the Hugging Face cache (~/.cache/huggingface/hub, or $HF_HUB_CACHE) or a "
        f"directory passed as {spec.option} DIR"
    )


def resolve_model_dir(name: str | None, spec: ModelSpec) -> Path:
    """Local directory of the model `name` (a path, or a hub id in the local cache).

    Never touches the network. Raises DetectorError naming what to download and where.
    """
    name = (name or spec.default_id).strip()
    path = Path(name).expanduser()
    if path.exists() or name.startswith((".", "/", "~")) or not _looks_like_repo_id(name):
        if not path.is_dir():
            raise DetectorError(
                f"{spec.role} model {name!r} not found: no such directory; "
                + download_hint(spec, name)
            )
        if not (path / "config.json").is_file():
            raise DetectorError(
                f"{spec.role} model directory {path} has no config.json (expected save_pretrained "
                f"layout: config.json, model.safetensors, processor and tokenizer files)"
            )
        return path
    try:
        from huggingface_hub import snapshot_download
        from huggingface_hub.errors import LocalEntryNotFoundError
    except ImportError as exc:
        raise DetectorError(f"the {spec.role} detector needs transformers: {INSTALL_HINT}") from exc
    try:
        snap = Path(snapshot_download(name, local_files_only=True))
    except (LocalEntryNotFoundError, FileNotFoundError, OSError, ValueError) as exc:
        raise DetectorError(
            f"{spec.role} model {name!r} is not in the local Hugging Face cache and iw never "
            f"downloads at run time; " + download_hint(spec, name)
        ) from exc
    if not (snap / "config.json").is_file():
        raise DetectorError(
            f"{spec.role} model {name!r} in the Hugging Face cache ({snap}) is incomplete: no "
            f"config.json; " + download_hint(spec, name)
        )
    return snap


def read_model_type(path: Path, spec: ModelSpec) -> str:
    """`model_type` of the config in `path`, checked against what the back-end accepts."""
    cfg_file = path / "config.json"
    try:
        cfg = json.loads(cfg_file.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise DetectorError(f"{cfg_file}: unreadable model config ({exc})") from exc
    model_type = str(cfg.get("model_type", "")) if isinstance(cfg, dict) else ""
    if model_type not in spec.model_types:
        raise DetectorError(
            f"{path}: model_type {model_type or 'missing'!r} is not a {spec.role} model "
            f"(expected {' or '.join(spec.model_types)}; e.g. {spec.default_id})"
        )
    return model_type


@contextlib.contextmanager
def quiet_transformers() -> Iterator[None]:
    """Silence transformers' loading bars and fallback warnings, restoring them afterwards."""
    from transformers.utils import logging as hf_logging

    verbosity = hf_logging.get_verbosity()
    bars = hf_logging.is_progress_bar_enabled()
    hf_logging.set_verbosity_error()
    hf_logging.disable_progress_bar()
    try:
        yield
    finally:
        hf_logging.set_verbosity(verbosity)
        if bars:
            hf_logging.enable_progress_bar()


def load_pretrained(
    name: str | None, spec: ModelSpec, *, auto_model: str, device: str = "cpu"
) -> LoadedModel:
    """Load model + processor of `name` (offline), in eval mode on `device`.

    `auto_model` names the transformers Auto class (`AutoModelForZeroShotObjectDetection`,
    `AutoModel`, ...) used to build the model from its config.
    """
    transformers = require_transformers(spec.role)
    device = check_device(device)
    path = resolve_model_dir(name, spec)
    model_type = read_model_type(path, spec)
    auto_cls = getattr(transformers, auto_model)
    with quiet_transformers():
        try:
            processor = transformers.AutoProcessor.from_pretrained(str(path), local_files_only=True)
        except (OSError, ValueError, TypeError, KeyError) as exc:
            raise DetectorError(
                f"{path}: cannot load the {spec.role} processor/tokenizer "
                f"({_first_line(exc)}); save it with processor.save_pretrained(DIR)"
            ) from exc
        try:
            model = auto_cls.from_pretrained(str(path), local_files_only=True)
        except (OSError, ValueError, TypeError, KeyError, RuntimeError) as exc:
            raise DetectorError(
                f"{path}: cannot load the {spec.role} weights ({_first_line(exc)})"
            ) from exc
    model = model.to(device).eval()
    return LoadedModel(model, processor, path, model_type, device)


def _looks_like_repo_id(name: str) -> bool:
    parts = name.split("/")
    return len(parts) == 2 and all(p and not p.startswith(".") for p in parts)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__

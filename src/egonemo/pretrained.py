"""The models that ship inside the package: what a user runs zero-shot, without training.

Each is an egonemo checkpoint (:func:`egonemo.model.estimator.save_checkpoint`: weights and
the config that builds the network, loaded with ``torch.load(weights_only=True)``) under
``egonemo/resources/pretrained/``, and is checked against the SHA-256 recorded here before it
is read, so that a damaged or replaced file is refused with a clear error instead of giving
wrong maps. How each was made, and how well it does, is its model card (``docs/pretrained.md``).

Anywhere a checkpoint path is taken, ``pretrained:NAME`` names a packaged model instead.
"""

from __future__ import annotations

import hashlib
import os
from importlib import resources
from pathlib import Path
from typing import NamedTuple

from egonemo.errors import CheckpointError

PREFIX = "pretrained:"
"""A checkpoint argument ``pretrained:NAME`` names a packaged model."""


class PretrainedModel(NamedTuple):
    """One packaged model."""

    file: str
    """Its file under ``egonemo/resources/pretrained/``."""
    sha256: str
    """The SHA-256 of that file, as written when it was packaged."""
    summary: str
    """One line for ``egonemo info`` and the messages that name it."""


PRETRAINED: dict[str, PretrainedModel] = {
    "egonemo-synth": PretrainedModel(
        file="egonemo-synth.pt",
        sha256="9d5acf67853f2356f849a5c690b62ae3093e2060f223079e27c62e66dc132ba8",
        summary="egonemo-synth-v2 fine-tuned 2,978 steps on world v3 (1,280 places whose "
        "conventions and traffic are drawn), read in a canonical frame (docs/pretrained.md)",
    ),
    "egonemo-synth-v2": PretrainedModel(
        file="egonemo-synth-v2.pt",
        sha256="3598758ab26c09feadc647e7720fb09e30aa766f0a8d588b3ded8c9a74a75b75",
        summary="egonemo-synth trained on world v2 (everyone keeps right): 14,020 steps on 320 "
        "places, then 1,490 on 1,280 read in a canonical frame (docs/pretrained.md)",
    ),
    "egonemo-synth-v1": PretrainedModel(
        file="egonemo-synth-v1.pt",
        sha256="b53038b335f8f53170c9b080f7bbc3a1240835ad140bd7ca770cafb2b704ad27",
        summary="the first stage of egonemo-synth: 14,020 steps on 320 places, scans read as "
        "recorded, as the paper reads them (docs/pretrained.md)",
    ),
    "egonemo-synth-edge": PretrainedModel(
        file="egonemo-synth-edge.pt",
        sha256="7e438d5be56276bbd8edc3ea69c969aa5b88f493e479e4a429708a2c303d0d5c",
        summary="the edge network (configs/pretrained-edge.yaml), same data and recipe; "
        "for a few ms per scan on a CPU (docs/pretrained.md)",
    ),
}
"""The packaged models by name."""

DEFAULT = "egonemo-synth"
"""The model a command uses when it is given no ``--checkpoint``."""


def pretrained_dir() -> Path:
    """The folder the packaged weights live in."""
    return Path(str(resources.files("egonemo") / "resources" / "pretrained"))


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def pretrained_checkpoint(name: str = DEFAULT) -> Path:
    """The verified path of the packaged model ``name``; raises :class:`CheckpointError`."""
    entry = PRETRAINED.get(name)
    if entry is None:
        known = ", ".join(sorted(PRETRAINED)) or "none in this build"
        raise CheckpointError(f"no pretrained model named {name!r}; packaged: {known}")
    path = pretrained_dir() / entry.file
    if not path.is_file():
        raise CheckpointError(
            f"pretrained model {name!r}: its weights {path} are missing from the installed "
            "package; reinstall egonemo (pip install --force-reinstall egonemo)"
        )
    found = sha256_of(path)
    if found != entry.sha256:
        raise CheckpointError(
            f"pretrained model {name!r}: {path} has SHA-256 {found}, expected {entry.sha256}; "
            "the file is damaged or was replaced; reinstall egonemo"
        )
    return path


def resolve_checkpoint(spec: str | os.PathLike[str] | None) -> Path:
    """A checkpoint argument as a path: ``pretrained:NAME`` (verified), or ``None`` for the
    default packaged model (the caller says so), or a file path as given."""
    if spec is None:
        return pretrained_checkpoint(DEFAULT)
    text = os.fspath(spec)
    if text.startswith(PREFIX):
        return pretrained_checkpoint(text[len(PREFIX) :])
    return Path(text)


def checkpoint_label(spec: str | os.PathLike[str] | None) -> str:
    """How a message names the model a checkpoint argument stands for."""
    if spec is None:
        return f"the pretrained model {DEFAULT} (docs/pretrained.md; --checkpoint to use another)"
    return os.fspath(spec)

"""Where torch runs: the `device` config key (auto | cpu | cuda), for behavioural cloning, the
search's child trainings and adaptation's batched forward passes of a population
(`adapt.policy.PolicyFamily.act`; the rest of adaptation stays on the CPU)."""

from __future__ import annotations


def torch_device(device: str) -> str:
    """ "cpu" or "cuda" for `device`: auto takes a GPU when torch sees one; cuda without one is
    an error that names the key (on a CPU-only machine every task runs with auto or cpu)."""
    import torch  # here, not at import: config validation must not pay torch's import

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError(
            "device='cuda' is not allowed here: torch sees no CUDA device "
            "(torch.cuda.is_available() is False); use device=auto or device=cpu"
        )
    if device not in ("cpu", "cuda"):
        raise ValueError(f"device={device!r} is not allowed: choose one of auto, cpu, cuda")
    return device


def lightning_accelerator(device: str) -> str:
    """Lightning's `accelerator` for `device` ("cpu" or "gpu")."""
    return "gpu" if torch_device(device) == "cuda" else "cpu"

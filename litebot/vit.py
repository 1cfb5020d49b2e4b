"""DINO's vision transformer in plain torch, for demonstration retrieval as in the thesis (3.4).

The thesis (after DINOBot) embeds the live image and each demonstration's context image with
DINO (Caron et al. 2021), a ViT trained by self-distillation, and compares the CLS embeddings by
cosine similarity. This module builds that network from its architecture alone (Dosovitskiy et
al. 2021): patches of P x P pixels projected to D dimensions by a strided convolution, a learnt
CLS token and position embeddings prepended and added, ``depth`` pre-norm blocks of multi-head
self-attention and a 4x MLP with GELU, a final LayerNorm (eps 1e-6). Parameter names follow the
official DINO checkpoints (``cls_token``, ``pos_embed``, ``patch_embed.proj.*``,
``blocks.{i}.norm1.*``, ``blocks.{i}.attn.qkv.*``, ``blocks.{i}.attn.proj.*``,
``blocks.{i}.norm2.*``, ``blocks.{i}.mlp.fc1.*``, ``blocks.{i}.mlp.fc2.*``, ``norm.*``) so their
``*_pretrain.pth`` files load as they are.

No weights ship with litebot and none can be downloaded here: :func:`load_dino` reads a local
file (``path=``), or a torch hub cache if one holds DINO's file, and otherwise raises
:class:`WeightsNotFound` saying where it looked. ``torch`` is imported inside these functions,
never when ``litebot`` is imported.
"""

from __future__ import annotations

import functools
import hashlib
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["ARCHS", "WeightsNotFound", "WeightsMismatch", "build_vit", "load_dino", "embed",
           "preprocess", "cosine_similarity", "DinoModel"]

#: name: (patch size, embed dim, depth, heads) and the official checkpoint file name.
ARCHS = {
    "vit_small16": dict(patch=16, dim=384, depth=12, heads=6, file="dino_deitsmall16_pretrain.pth"),
    "vit_base16": dict(patch=16, dim=768, depth=12, heads=12, file="dino_vitbase16_pretrain.pth"),
    "vit_base8": dict(patch=8, dim=768, depth=12, heads=12, file="dino_vitbase8_pretrain.pth"),
}
DEFAULT_ARCH = "vit_base8"  # the thesis's 768-vector (3.4); DINOBot used ViT-B/8
IMAGE_SIZE = 224  # the centre crop DINO was trained and evaluated on
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
ENV_WEIGHTS = "LITEBOT_DINO_WEIGHTS"


class WeightsNotFound(FileNotFoundError):
    """No DINO weights on this machine; the message lists where :func:`load_dino` looked."""


class WeightsMismatch(ValueError):
    """A checkpoint whose parameters do not fit the architecture (missing, unexpected or
    mis-shaped keys); the message names the first offenders."""


def _layers():
    """The ViT's parts (patch embedding, transformer block), as torch classes defined on first
    use; ``(PatchEmbed, Block)``."""
    from torch import nn
    import torch.nn.functional as F

    class PatchEmbed(nn.Module):
        def __init__(self, patch, dim, in_chans=3):
            super().__init__()
            self.patch = patch
            self.proj = nn.Conv2d(in_chans, dim, kernel_size=patch, stride=patch)

        def forward(self, x):  # (B, 3, H, W) -> (B, N, D)
            return self.proj(x).flatten(2).transpose(1, 2)

    class Attention(nn.Module):
        def __init__(self, dim, heads):
            super().__init__()
            self.heads = heads
            self.qkv = nn.Linear(dim, 3 * dim, bias=True)
            self.proj = nn.Linear(dim, dim)

        def forward(self, x):
            B, N, D = x.shape
            q, k, v = self.qkv(x).reshape(B, N, 3, self.heads, D // self.heads).permute(2, 0, 3, 1, 4)
            out = F.scaled_dot_product_attention(q, k, v)  # softmax(q k^T / sqrt(d)) v per head
            return self.proj(out.transpose(1, 2).reshape(B, N, D))

    class Mlp(nn.Module):
        def __init__(self, dim, hidden):
            super().__init__()
            self.fc1 = nn.Linear(dim, hidden)
            self.fc2 = nn.Linear(hidden, dim)

        def forward(self, x):
            return self.fc2(F.gelu(self.fc1(x)))

    class Block(nn.Module):
        def __init__(self, dim, heads, mlp_ratio=4.0):
            super().__init__()
            self.norm1 = nn.LayerNorm(dim, eps=1e-6)
            self.attn = Attention(dim, heads)
            self.norm2 = nn.LayerNorm(dim, eps=1e-6)
            self.mlp = Mlp(dim, int(dim * mlp_ratio))

        def forward(self, x):  # pre-norm residual blocks
            x = x + self.attn(self.norm1(x))
            return x + self.mlp(self.norm2(x))

    return PatchEmbed, Block


@functools.lru_cache(maxsize=None)
def _modules():
    """The ViT's torch class, defined on first use (once) so that importing litebot never
    imports torch."""
    import torch
    from torch import nn
    import torch.nn.functional as F

    PatchEmbed, Block = _layers()

    class VisionTransformer(nn.Module):
        """ViT with a CLS token; ``forward`` returns the normalised CLS embedding (B, D)."""

        def __init__(self, patch=16, dim=768, depth=12, heads=12, image_size=IMAGE_SIZE):
            super().__init__()
            self.patch, self.dim = patch, dim
            self.patch_embed = PatchEmbed(patch, dim)
            n = (image_size // patch) ** 2
            self.cls_token = nn.Parameter(torch.zeros(1, 1, dim))
            self.pos_embed = nn.Parameter(torch.zeros(1, n + 1, dim))
            self.blocks = nn.ModuleList(Block(dim, heads) for _ in range(depth))
            self.norm = nn.LayerNorm(dim, eps=1e-6)
            nn.init.trunc_normal_(self.pos_embed, std=0.02)
            nn.init.trunc_normal_(self.cls_token, std=0.02)

        def positions(self, h, w):
            """Position embeddings for an h x w patch grid, bicubically resized when the grid
            differs from the one trained on."""
            pos = self.pos_embed
            n = pos.shape[1] - 1
            side = int(math.sqrt(n))
            if h * w == n and h == w:
                return pos
            grid = pos[:, 1:].reshape(1, side, side, -1).permute(0, 3, 1, 2)
            grid = F.interpolate(grid, size=(h, w), mode="bicubic", align_corners=False)
            return torch.cat([pos[:, :1], grid.permute(0, 2, 3, 1).reshape(1, h * w, -1)], dim=1)

        def forward(self, x):
            B, _, H, W = x.shape
            tokens = self.patch_embed(x)
            tokens = torch.cat([self.cls_token.expand(B, -1, -1), tokens], dim=1)
            tokens = tokens + self.positions(H // self.patch, W // self.patch)
            for block in self.blocks:
                tokens = block(tokens)
            return self.norm(tokens)[:, 0]

    return VisionTransformer


def build_vit(arch: str = DEFAULT_ARCH, **dims):
    """A randomly initialised ViT in eval mode.

    Parameters
    ----------
    arch : str
        One of :data:`ARCHS`, or ``"custom"`` with ``patch``, ``dim``, ``depth``, ``heads`` given
        (tests build a tiny one: ``build_vit("custom", patch=16, dim=32, depth=2, heads=2)``).
    """
    VisionTransformer = _modules()
    if arch != "custom":
        if arch not in ARCHS:
            raise ValueError(f"unknown arch {arch!r}; choose one of {list(ARCHS)} or 'custom'")
        dims = {**{k: ARCHS[arch][k] for k in ("patch", "dim", "depth", "heads")}, **dims}
    return VisionTransformer(**dims).eval()


def preprocess(rgb: np.ndarray, size: int = IMAGE_SIZE):
    """The thesis's input: resize the short side to ``size`` (bicubic), take the centre
    ``size x size`` crop, scale to [0, 1] and normalise with ImageNet's mean and std.

    Parameters
    ----------
    rgb : ndarray of shape (H, W, 3), uint8

    Returns
    -------
    torch.Tensor of shape (1, 3, size, size), float32
    """
    import cv2
    import torch

    h, w = rgb.shape[:2]
    s = size / min(h, w)
    img = cv2.resize(rgb, (max(size, round(w * s)), max(size, round(h * s))), interpolation=cv2.INTER_CUBIC)
    top, left = (img.shape[0] - size) // 2, (img.shape[1] - size) // 2
    img = img[top:top + size, left:left + size].astype(np.float32) / 255.0
    img = (img - np.array(IMAGENET_MEAN, np.float32)) / np.array(IMAGENET_STD, np.float32)
    return torch.from_numpy(np.ascontiguousarray(img.transpose(2, 0, 1)))[None]


@dataclass
class DinoModel:
    """A ViT and where its weights came from (``weights_id`` keys the embedding cache)."""

    net: object
    arch: str
    weights_id: str
    path: str


def embed(model, images, size: int = IMAGE_SIZE) -> np.ndarray:
    """CLS embeddings of RGB images.

    Parameters
    ----------
    model : DinoModel or torch.nn.Module
    images : ndarray of shape (H, W, 3) or list of them, uint8

    Returns
    -------
    ndarray of shape (N, D), float32
    """
    import torch

    net = model.net if isinstance(model, DinoModel) else model
    if isinstance(images, np.ndarray) and images.ndim == 3:
        images = [images]
    with torch.inference_mode():
        return np.concatenate([net(preprocess(im, size)).numpy() for im in images]).astype(np.float32)


def cosine_similarity(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cosine similarity of every row of ``a`` (M, D) with every row of ``b`` (N, D): (M, N)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    a = a / np.maximum(np.linalg.norm(a, axis=1, keepdims=True), 1e-12)
    b = b / np.maximum(np.linalg.norm(b, axis=1, keepdims=True), 1e-12)
    return a @ b.T


def _candidates(arch: str | None):
    """Places a DINO checkpoint may be, in order: $LITEBOT_DINO_WEIGHTS, the torch hub cache."""
    out = []
    if os.environ.get(ENV_WEIGHTS):
        out.append((Path(os.environ[ENV_WEIGHTS]), arch))
    try:
        import torch

        hub = Path(torch.hub.get_dir()) / "checkpoints"
    except Exception:  # noqa: BLE001 - a broken hub setting just means no cache
        hub = None
    if hub is not None:
        names = [arch] if arch else [DEFAULT_ARCH] + [a for a in ARCHS if a != DEFAULT_ARCH]
        out += [(hub / ARCHS[a]["file"], a) for a in names if a in ARCHS]
    return out


def _arch_from_state(state: dict) -> str | None:
    """Guess the architecture from the patch projection's shape."""
    w = state.get("patch_embed.proj.weight")
    if w is None:
        return None
    for name, a in ARCHS.items():
        if tuple(w.shape) == (a["dim"], 3, a["patch"], a["patch"]):
            return name
    return None


def check_state_dict(net, state: dict, source: str) -> None:
    """Raise :class:`WeightsMismatch` naming the first missing, unexpected or mis-shaped keys."""
    own = net.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    shapes = [f"{k} {tuple(state[k].shape)} (needs {tuple(own[k].shape)})" for k in own
              if k in state and tuple(state[k].shape) != tuple(own[k].shape) and k != "pos_embed"]
    problems = []
    if missing:
        problems.append(f"missing keys {missing[:3]}{' ...' if len(missing) > 3 else ''} ({len(missing)})")
    if unexpected:
        problems.append(f"unexpected keys {unexpected[:3]}{' ...' if len(unexpected) > 3 else ''} "
                        f"({len(unexpected)})")
    if shapes:
        problems.append(f"shape mismatch {shapes[:3]}")
    if problems:
        raise WeightsMismatch(f"{source} does not fit a {type(net).__name__} of dim {net.dim}, patch "
                              f"{net.patch}: " + "; ".join(problems) + ". Is it a DINO ViT "
                              f"*_pretrain.pth backbone of that architecture ({list(ARCHS)})?")


def load_state_dict(net, state: dict, source: str = "state dict"):
    """Load DINO-named weights into ``net``, resizing ``pos_embed`` if its grid differs."""
    import torch

    state = dict(state)
    for prefix in ("module.", "backbone."):  # training checkpoints wrap the backbone
        if state and all(k.startswith(prefix) for k in state):
            state = {k[len(prefix):]: v for k, v in state.items()}
    check_state_dict(net, state, source)
    pos = state["pos_embed"]
    own = net.pos_embed
    if pos.shape != own.shape:
        if pos.shape[-1] != own.shape[-1]:
            raise WeightsMismatch(f"{source}: pos_embed {tuple(pos.shape)} has another width than "
                                  f"{tuple(own.shape)}")
        side = int(math.sqrt(own.shape[1] - 1))
        tmp = torch.nn.Parameter(pos.clone())
        saved, net.pos_embed = net.pos_embed, tmp
        with torch.no_grad():
            state["pos_embed"] = net.positions(side, side).detach().clone()
        net.pos_embed = saved
    net.load_state_dict(state, strict=True)
    return net


def _weights_id(path: Path) -> str:
    st = path.stat()
    return hashlib.sha256(f"{path.resolve()}:{st.st_size}:{int(st.st_mtime)}".encode()).hexdigest()[:16]


def load_dino(path=None, arch: str | None = None, threads: int | None = None) -> DinoModel:
    """DINO with its pretrained weights, from a local file.

    Parameters
    ----------
    path : str or Path, optional
        A ``state_dict`` saved with ``torch.save`` (DINO's ``dino_vitbase8_pretrain.pth`` etc.).
        When None: ``$LITEBOT_DINO_WEIGHTS``, then ``torch.hub.get_dir()/checkpoints/<DINO file>``.
    arch : str, optional
        One of :data:`ARCHS`; read off the file's patch projection when None.
    threads : int, optional
        ``torch.set_num_threads`` before building.

    Raises
    ------
    WeightsNotFound
        No file at ``path`` or in any place looked at; the message lists them and says how to
        provide one (no download is attempted).
    WeightsMismatch
        The file does not fit the architecture.
    """
    import torch

    if threads:
        torch.set_num_threads(int(threads))
    if path is not None:
        tried = [(Path(path), arch)]
    else:
        tried = _candidates(arch)
    found = next(((p, a) for p, a in tried if p.is_file()), None)
    if found is None:
        where = "\n  ".join(str(p) for p, _ in tried) or "(nowhere: no path and no torch hub)"
        raise WeightsNotFound(
            "no DINO weights found; looked at:\n  " + where + "\nNothing is downloaded. Copy a "
            "checkpoint (e.g. dino_vitbase8_pretrain.pth from the DINO repository's release page) "
            f"onto this machine and pass retrieve(..., method='dino', vit_weights=PATH), set "
            f"${ENV_WEIGHTS}, or put it in the torch hub cache's checkpoints/ folder.")
    file, arch = found
    try:
        state = torch.load(file, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - report any unreadable file the same way
        raise WeightsMismatch(f"{file}: not a readable torch state dict ({e})") from None
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    arch = arch or _arch_from_state(state)
    if arch is None:
        w = state.get("patch_embed.proj.weight")
        raise WeightsMismatch(f"{file}: cannot tell the architecture: patch_embed.proj.weight is "
                              f"{None if w is None else tuple(w.shape)}, none of {list(ARCHS)}; "
                              "pass arch=")
    net = load_state_dict(build_vit(arch), state, str(file))
    return DinoModel(net.eval(), arch, f"{arch}:{_weights_id(file)}", str(file))

"""The plain-torch DINO ViT (:mod:`litebot.vit`) on a tiny random network: no weights needed."""

import subprocess
import sys

import numpy as np
import pytest

import torch  # noqa: E402

from litebot import vit  # noqa: E402

TINY = dict(patch=16, dim=32, depth=2, heads=2)


@pytest.fixture(scope="module")
def tiny():
    torch.manual_seed(0)
    return vit.build_vit("custom", **TINY)


def images(n=3, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (120, 160, 3), dtype=np.uint8) for _ in range(n)]


def test_import_litebot_does_not_import_torch():
    code = "import sys, litebot, litebot.retrieval; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_parameter_names_match_dino(tiny):
    names = set(tiny.state_dict())
    assert {"cls_token", "pos_embed", "patch_embed.proj.weight", "patch_embed.proj.bias",
            "norm.weight", "norm.bias"} <= names
    for i in range(TINY["depth"]):
        for part in ("norm1", "attn.qkv", "attn.proj", "norm2", "mlp.fc1", "mlp.fc2"):
            assert {f"blocks.{i}.{part}.weight", f"blocks.{i}.{part}.bias"} <= names
    assert tiny.pos_embed.shape == (1, (224 // 16) ** 2 + 1, 32)
    assert tiny.norm.eps == 1e-6


def test_shapes_and_determinism(tiny):
    x = vit.preprocess(images(1)[0])
    assert tuple(x.shape) == (1, 3, 224, 224)
    assert abs(float(x.mean())) < 3  # ImageNet-normalised
    e1 = vit.embed(tiny, images())
    e2 = vit.embed(tiny, images())
    assert e1.shape == (3, 32) and e1.dtype == np.float32
    np.testing.assert_array_equal(e1, e2)


def test_pos_embed_interpolated_for_another_grid(tiny):
    with torch.inference_mode():
        out = tiny(torch.zeros(1, 3, 160, 256))
    assert tuple(out.shape) == (1, 32)


def test_state_dict_round_trip(tiny, tmp_path):
    path = tmp_path / "tiny.pth"
    torch.save(tiny.state_dict(), path)
    other = vit.build_vit("custom", **TINY)
    vit.load_state_dict(other, torch.load(path, weights_only=True), str(path))
    np.testing.assert_allclose(vit.embed(other, images()), vit.embed(tiny, images()), atol=1e-6)


def test_cosine_similarity_is_the_cosine_of_the_angle():
    """Against angles known by hand: 0, 90 and 45 degrees, the cube diagonal's, and a zero
    vector (similar to nothing); the lengths do not count."""
    a = np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    b = np.array([[2.0, 0.0, 0.0], [0.0, 3.0, 0.0], [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
    r2, r3 = np.sqrt(2.0), np.sqrt(3.0)
    np.testing.assert_allclose(vit.cosine_similarity(a, b),
                               [[1.0, 0.0, 1 / r3, 0.0], [1 / r2, 1 / r2, 2 / (r2 * r3), 0.0]],
                               atol=1e-12)


def test_a_noisy_copy_ranks_its_original_first(tiny):
    """Queries that are not the keys (each image with +-20 grey levels of noise) against the
    four originals: each finds its own. (An image against itself would prove nothing: a cosine
    matrix's diagonal is 1 and its rows' maximum for any embeddings.)"""
    ims = images(4, seed=1)
    rng = np.random.default_rng(2)
    noisy = [np.clip(im.astype(int) + rng.integers(-20, 21, im.shape), 0, 255).astype(np.uint8)
             for im in ims]
    S = vit.cosine_similarity(vit.embed(tiny, noisy), vit.embed(tiny, ims))
    assert [int(np.argmax(row)) for row in S] == [0, 1, 2, 3], S


def test_wrong_architecture_names_the_keys(tiny, tmp_path):
    state = dict(tiny.state_dict())
    del state["blocks.1.mlp.fc2.bias"]
    state["head.weight"] = torch.zeros(10, 32)
    with pytest.raises(vit.WeightsMismatch, match=r"missing keys \['blocks.1.mlp.fc2.bias'\].*"
                                                  r"unexpected keys \['head.weight'\]"):
        vit.load_state_dict(vit.build_vit("custom", **TINY), state, "tiny.pth")
    wide = vit.build_vit("custom", patch=16, dim=48, depth=2, heads=2).state_dict()
    with pytest.raises(vit.WeightsMismatch, match="shape mismatch"):
        vit.load_state_dict(vit.build_vit("custom", **TINY), wide, "wide.pth")
    # a tiny checkpoint given to load_dino: no known architecture fits it
    path = tmp_path / "tiny.pth"
    torch.save(tiny.state_dict(), path)
    with pytest.raises(vit.WeightsMismatch, match="patch_embed.proj.weight"):
        vit.load_dino(path)
    with pytest.raises(vit.WeightsMismatch, match="shape mismatch|missing"):
        vit.load_dino(path, arch="vit_small16")


def test_no_weights_says_where_it_looked(tmp_path, monkeypatch):
    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))
    monkeypatch.delenv(vit.ENV_WEIGHTS, raising=False)
    with pytest.raises(vit.WeightsNotFound) as e:
        vit.load_dino()
    assert "dino_vitbase8_pretrain.pth" in str(e.value) and str(tmp_path / "hub") in str(e.value)
    assert "vit_weights=" in str(e.value)
    with pytest.raises(vit.WeightsNotFound, match="nowhere.pth"):
        vit.load_dino(tmp_path / "nowhere.pth")


def test_retrieve_dino_without_weights_fails_clearly(tmp_path, monkeypatch):
    from litebot.demo import load_corpus
    from litebot.retrieval import retrieve
    import shutil
    from pathlib import Path

    monkeypatch.setattr(torch.hub, "get_dir", lambda: str(tmp_path / "hub"))
    monkeypatch.delenv(vit.ENV_WEIGHTS, raising=False)
    src = Path(__file__).resolve().parents[1] / "data" / "demos" / "ball"
    shutil.copytree(src, tmp_path / "c" / "ball")
    corpus = load_corpus(tmp_path / "c")
    with pytest.raises(vit.WeightsNotFound):
        retrieve(corpus, corpus.demos[0].context, method="dino")

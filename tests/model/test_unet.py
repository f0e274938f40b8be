import numpy as np
import pytest
import torch
import torch.nn as nn
from dataclasses import replace

from lhd.config import ConfigError, ModelConfig
from lhd.model.unet import ScoreNet, sinusoidal_embedding
from lhd.geometry.readout import bilinear
from lhd.training.loop import field_at_grid_positions

CFG = ModelConfig(channels=(8, 16, 16), head_width=16, embed_dim=16, heads=2, text_dim=12)


def _inputs(b=2, hw=32, t=5):
    g = torch.Generator().manual_seed(0)
    tok = torch.randn(b, t, 12, generator=g)
    mask = torch.ones(b, t, dtype=torch.bool)
    mask[:, 3:] = False
    return torch.rand(b, 3, hw, hw, generator=g), tok, mask, torch.randn(b, 12, generator=g)


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    m = ScoreNet(CFG).eval()
    for p in m.parameters():                       # zero-initialised attention outputs: give them weight
        if p.abs().sum() == 0:
            torch.nn.init.normal_(p, std=0.1)
    return m


def test_shapes_grid_and_positions(net):
    img, tok, mask, pooled = _inputs()
    sigma = torch.tensor([0.02, 0.1, 1.0])
    f, logits, goal, _ = net(img, tok, mask, pooled, sigma)
    assert f.shape == (2, 3, 32, 32, 2) and logits.shape == (2, 1, 32, 32) and goal.shape == (2, 1, 32, 32)
    pos = torch.rand(2, 3, 7, 2) * 2 - 1
    fp, _, _, _ = net(img, tok, mask, pooled, sigma, pos)
    assert fp.shape == (2, 3, 7, 2)
    with pytest.raises(ConfigError):
        ModelConfig(channels=(6, 16)).validate()


def test_readout_at_positions_equals_planner_bilinear_of_the_grid(net):
    """Training reads F at continuous positions; planning reads the grid with the sampler's
    bilinear interpolation. The two must be the same function of position."""
    img, tok, mask, pooled = _inputs(b=1)
    sigma = torch.tensor([0.05, 0.5])
    with torch.no_grad():
        grid, _, _, _ = net(img, tok, mask, pooled, sigma)
        pos = torch.rand(1, 2, 50, 2) * 1.9 - 0.95
        at, _, _, _ = net(img, tok, mask, pooled, sigma, pos)
        target_read = field_at_grid_positions(grid, pos)
    for lv in range(2):
        ref = bilinear(grid[0, lv][None].numpy(), np.zeros(50, dtype=int), pos[0, lv].numpy().astype(float))
        np.testing.assert_allclose(at[0, lv].numpy(), ref, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(target_read[0, lv].numpy(), ref, rtol=1e-4, atol=1e-5)


def test_text_conditioning_mask_and_shared_image_features(net):
    img, tok, mask, pooled = _inputs()
    sigma = torch.tensor([0.1])
    with torch.no_grad():
        f, _, g, _ = net(img[:1].expand(2, -1, -1, -1), tok, mask, pooled, sigma)
        assert not torch.allclose(g[0], g[1])                   # grounding follows the instruction
        assert not torch.allclose(f[0], f[1])                   # another instruction, another field
        tok2 = tok.clone()
        tok2[:, 3:] = 100.0                                       # padding: masked out
        f2, _, _, _ = net(img[:1].expand(2, -1, -1, -1), tok2, mask, pooled, sigma)
        torch.testing.assert_close(f, f2)
        feats = net.encode(img[:1])                               # one encoder pass for both instructions
        shared = net.field(net.decode(feats.expand(torch.zeros(2, dtype=torch.long)), tok, mask, pooled), sigma)
        torch.testing.assert_close(shared, f, rtol=1e-4, atol=1e-5)


def test_level_embedding_distinguishes_levels():
    e = sinusoidal_embedding(torch.log(torch.tensor([0.02, 0.03, 1.0])) / 4, 16)
    assert e.shape == (3, 16)
    assert torch.all(e.abs() <= 1)
    assert (e[0] - e[1]).norm() > 1e-2 and (e[0] - e[2]).norm() > (e[0] - e[1]).norm()


def test_image_normalisation_makes_the_encoder_blind_to_brightness_gain_and_offset():
    torch.manual_seed(0)
    m = ScoreNet(ModelConfig(channels=(8, 16, 16), head_width=16, embed_dim=16, heads=2, text_dim=12,
                             input_norm="image")).eval()
    img = _inputs()[0]
    with torch.no_grad():
        ref = m.encode(img).obstacle_logits
        for shifted in (img * 0.35, 255 / 255 - (1 - img) * 0.45):        # the paper's Dark and Light
            torch.testing.assert_close(m.encode(shifted).obstacle_logits, ref, rtol=1e-3, atol=1e-4)
        plain = ScoreNet(CFG).eval()
        assert not torch.allclose(plain.encode(img * 0.35).obstacle_logits, plain.encode(img).obstacle_logits,
                                  atol=1e-3)
    with pytest.raises(ConfigError, match="input_norm"):
        ModelConfig(input_norm="per-pixel").validate()


def test_goal_context_branch_starts_at_zero_and_then_adds_to_the_keys():
    torch.manual_seed(0)
    cfg = ModelConfig(channels=(8, 16, 16), head_width=16, embed_dim=16, heads=2, text_dim=12, goal_context=8)
    plain, ctx = ScoreNet(replace(cfg, goal_context=0)).eval(), ScoreNet(cfg).eval()
    missing, unexpected = ctx.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and missing and all(k.startswith("goal_context.") for k in missing)
    img = _inputs()[0]
    with torch.no_grad():
        torch.testing.assert_close(ctx.encode(img).goal_keys, plain.encode(img).goal_keys)   # zero at start
        nn.init.normal_(ctx.goal_context[-1].weight)
        keys = ctx.encode(img).goal_keys
        assert not torch.allclose(keys, plain.encode(img).goal_keys, atol=1e-4)
    with pytest.raises(ConfigError, match="goal_context"):
        replace(cfg, goal_context=-1).validate()


def test_and_logits_is_the_logit_of_both_probabilities():
    from lhd.model.unet import and_logits
    a = torch.tensor([-30.0, -3.0, 0.0, 2.0, 8.0, 40.0])
    b = torch.tensor([0.5, 40.0, 0.0, -2.0, 8.0, 40.0])
    out = and_logits(a, b)
    assert torch.isfinite(out).all()
    torch.testing.assert_close(torch.sigmoid(out), torch.sigmoid(a) * torch.sigmoid(b), atol=1e-6, rtol=1e-5)
    assert (out <= torch.minimum(a, b) + 1e-5).all()           # AND never exceeds either


def test_the_object_head_starts_near_the_grounding_alone_and_then_gates_it():
    """Grown onto a model without it, the object head leaves the goal logits within a few hundredths
    (its bias: every cell an object); trained, a cell it calls no object has no goal there."""
    from lhd.model.unet import FALLBACK_MAX_SHARE, and_logits
    torch.manual_seed(0)
    cfg = replace(CFG, object_head=8)
    plain, obj = ScoreNet(CFG).eval(), ScoreNet(cfg).eval()
    missing, unexpected = obj.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and missing and all(k.startswith("object_head.") for k in missing)
    img, _, _, pooled = _inputs()
    with torch.no_grad():
        g0 = plain.ground(plain.encode(img), pooled)
        feats = obj.encode(img)
        assert feats.object_logits.shape == (2, 1, 32, 32) and plain.encode(img).object_logits is None
        assert (torch.sigmoid(obj.ground(feats, pooled)) - torch.sigmoid(g0)).abs().max() < 0.003
        nn.init.normal_(obj.object_head[-1].weight)
        nn.init.constant_(obj.object_head[-1].bias, -6.0)          # a head that sees no object anywhere
        feats = obj.encode(img)
        g = obj.ground(feats, pooled, fallback=False)
        torch.testing.assert_close(g, and_logits(g0, feats.object_logits))
        assert (g < g0 - 3).all()
        # no goal cell left, but an untrained grounding marks much of the map: no instance, the AND stands
        assert ((g0 > 0).float().mean(dim=(1, 2, 3)) > FALLBACK_MAX_SHARE).all()
        torch.testing.assert_close(obj.ground(feats, pooled), g)
        # the per-instruction expansion carries the object logits along
        ex = feats.expand(torch.tensor([1, 1, 0]))
        torch.testing.assert_close(ex.object_logits[0], feats.object_logits[1])
    with pytest.raises(ConfigError, match="object_head"):
        replace(cfg, object_head=-1).validate()


def test_the_object_gate_falls_back_to_the_grounding_where_it_leaves_no_goal():
    """A look-alike (grounding yes, object no) is dropped while the instance remains; where the object
    head misses the only instance the grounding alone stands, unless fallback=False (training's AND) or
    the grounding marks more than FALLBACK_MAX_SHARE of the cells (the floor read as the object)."""
    from lhd.model.unet import FALLBACK_MAX_SHARE, and_logits, gate_by_objects
    g = torch.full((3, 1, 16, 16), -5.0)
    g[:, 0, 1, 1] = 4.0                          # the instance
    g[:, 0, 2, 3] = 4.0                          # a look-alike of its colour
    g[2, 0, 8:] = 1.0                            # image 2: half the floor lit as well
    obj = torch.full((3, 1, 16, 16), -6.0)
    obj[0, 0, 1, 1] = 6.0                        # image 0: the head sees the instance; images 1 and 2: nothing
    out = gate_by_objects(g, obj)
    assert out[0, 0, 1, 1] > 0 and out[0, 0, 2, 3] < 0
    torch.testing.assert_close(out[0], and_logits(g, obj)[0])
    torch.testing.assert_close(out[1], g[1])
    assert (g[2] > 0).float().mean() > FALLBACK_MAX_SHARE >= (g[1] > 0).float().mean()
    torch.testing.assert_close(out[2], and_logits(g, obj)[2])
    assert (out[2] < 0).all()
    assert (gate_by_objects(g, obj, fallback=False)[1] < 0).all()
    assert gate_by_objects(g, None) is g                  # no object head: the grounding is the goal map
import json

import numpy as np
import pytest

from lhd.text.encoders import CLIPEncoder, EncoderError, load_encoder


def test_minilm_tokens_mask_pooled_and_cache(tmp_path):
    enc = load_encoder("minilm", max_tokens=16)
    e = enc.encode(["go to the apple", "head over to the red apple please", "go to the apple"])
    assert e.tokens.shape == (3, 16, 384) and e.mask.shape == (3, 16) and e.pooled.shape == (3, 384)
    n0, n1 = e.mask.sum(axis=1)[:2]
    assert 3 < n0 < n1 <= 16                                   # longer text, more tokens
    assert np.all(e.tokens[0, n0:] == 0)                       # padding is zero and masked
    np.testing.assert_array_equal(e.tokens[0], e.tokens[2])
    # sentence embeddings: a paraphrase is closer than another object
    a, b, c = enc.encode(["go to the apple", "head over to the apple", "go to the banana"]).pooled
    cos = lambda u, v: float(u @ v / np.linalg.norm(u) / np.linalg.norm(v))
    assert cos(a, b) > cos(a, c)
    # disk cache: a new encoder with the same cache dir reads the stored embedding
    from lhd.text.encoders import MiniLMEncoder
    disk = MiniLMEncoder.__new__(MiniLMEncoder)
    disk.__dict__.update(enc.__dict__)
    disk._memory = {}
    disk.cache_dir = tmp_path
    first = disk.encode(["reach the pear"]).pooled
    assert len(list(tmp_path.glob("*.npz"))) == 1
    disk._memory = {}
    disk._encode = lambda texts: pytest.fail("should come from the disk cache")
    np.testing.assert_array_equal(disk.encode(["reach the pear"]).pooled, first)


def test_an_instruction_encodes_to_the_same_bits_whatever_it_is_encoded_beside():
    """Each text alone: a cache (and so a plan) does not depend on the batch an instruction first came in."""
    from lhd.text.encoders import MiniLMEncoder
    alone, beside = MiniLMEncoder(cache_dir=None), MiniLMEncoder(cache_dir=None)
    beside._model = alone.model
    beside._torch = alone._torch
    a = alone.encode(["go to the apple"])
    b = beside.encode(["please head over to the big red apple on the left", "go to the apple"])
    np.testing.assert_array_equal(b.pooled[1], a.pooled[0])
    np.testing.assert_array_equal(b.tokens[1], a.tokens[0])


def _tiny_clip(d):
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer
    d.mkdir()
    letters = [chr(c) for c in range(ord("a"), ord("z") + 1)]
    vocab = {c: i for i, c in enumerate(letters)}
    vocab.update({c + "</w>": len(letters) + i for i, c in enumerate(letters)})
    vocab["<|startoftext|>"], vocab["<|endoftext|>"] = len(vocab), len(vocab) + 1
    (d / "vocab.json").write_text(json.dumps(vocab))
    (d / "merges.txt").write_text("#version: 0.2\n")
    tok = CLIPTokenizer(str(d / "vocab.json"), str(d / "merges.txt"))
    cfg = CLIPTextConfig(vocab_size=len(vocab), hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                         num_attention_heads=2, max_position_embeddings=40, bos_token_id=vocab["<|startoftext|>"],
                         eos_token_id=vocab["<|endoftext|>"], pad_token_id=vocab["<|endoftext|>"])
    CLIPTextModel(cfg).save_pretrained(str(d))
    tok.save_pretrained(str(d))


def test_clip_text_tower_from_a_local_tiny_random_config(tmp_path):
    _tiny_clip(tmp_path / "clip")
    enc = CLIPEncoder(max_tokens=24, path=tmp_path / "clip")
    assert enc.dim == 32
    e = enc.encode(["go to the apple", "go to the banana"])
    assert e.tokens.shape == (2, 24, 32) and e.pooled.shape == (2, 32)
    assert e.mask[0].sum() == len("gototheapple") + 2            # one token per letter + start + end
    assert not np.allclose(e.pooled[0], e.pooled[1])
    # frozen
    assert all(not p.requires_grad for p in enc.model.parameters())
    # the same spec through load_encoder
    assert load_encoder(f"clip:{tmp_path / 'clip'}", 24).encode(["go to the apple"]).tokens.shape == (1, 24, 32)


def test_unknown_encoder_and_missing_weights_say_how_to_fix(tmp_path, monkeypatch):
    with pytest.raises(EncoderError, match="unknown text encoder 'bert'.*minilm, clip"):
        load_encoder("bert")
    monkeypatch.delenv("LHD_CLIP_PATH", raising=False)
    with pytest.raises(EncoderError, match="LHD_CLIP_PATH"):
        CLIPEncoder()
    with pytest.raises(EncoderError, match="config.json missing"):
        CLIPEncoder(path=tmp_path)


def test_a_cached_instruction_needs_no_sentence_transformers(tmp_path):
    """The minilm model loads on the first text missing from the disk cache; a fresh process whose
    texts are all cached never imports sentence-transformers, and gets the same embedding."""
    import subprocess
    import sys
    code = ("import sys, numpy as np\n"
            "from lhd.text.encoders import load_encoder\n"
            f"e = load_encoder('minilm', 16, cache_dir={str(tmp_path)!r}).encode(['go to the lemon']).pooled\n"
            "np.save(sys.argv[1], e)\n"
            "print('sentence_transformers' in sys.modules)\n")
    runs = [subprocess.run([sys.executable, "-c", code, str(tmp_path / f"{k}.npy")], capture_output=True, text=True,
                           check=True, timeout=300).stdout.split()[-1] for k in range(2)]
    assert runs == ["True", "False"]                     # computed once, then read from the cache
    np.testing.assert_array_equal(np.load(tmp_path / "0.npy"), np.load(tmp_path / "1.npy"))

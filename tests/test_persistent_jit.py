"""jaxbody.persistent_jit: a traced program stored by one process and run by the next, the same answers as jit."""

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

MODULE = textwrap.dedent('''
    import sys
    import equinox as eqx
    import jax
    import jax.numpy as jnp
    import numpy as np
    from jaxbody.persistent_jit import persistent_jit

    class Scale(eqx.Module):
        factor: jax.Array
        power: int = eqx.field(static=True)

    @persistent_jit
    def f(scale, x, shift):
        print("traced", file=sys.stderr)  # once per trace: a stored program is not traced
        return (scale.factor * x ** scale.power + shift, jnp.sum(x))

    def run(n, power, shift):
        a, b = f(Scale(jnp.float32(2.0), power), jnp.arange(n, dtype=jnp.float32), jnp.float32(shift))
        print(np.asarray(a).tolist(), float(b))
''')


def _run(tmp_path, *calls, cache=True):
    """A fresh interpreter running ``run(...)`` for each call; (stdout lines, how many traces)."""
    (tmp_path / "mod_pjit.py").write_text(MODULE)
    setup = f"jax.config.update('jax_compilation_cache_dir', {str(tmp_path / 'jax')!r}); " if cache else ""
    code = "import jax; " + setup + "import mod_pjit; " + "; ".join(f"mod_pjit.run{c}" for c in calls)
    env = dict(os.environ, PYTHONPATH=f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.splitlines(), out.stderr.count("traced")


def _stored(tmp_path):
    folder = tmp_path / "jax" / "exported"
    return sorted(folder.iterdir()) if folder.is_dir() else []


def test_a_second_process_runs_the_stored_program_with_the_same_answers(tmp_path):
    first, traced = _run(tmp_path, (4, 2, 1.0))
    assert first == ["[1.0, 3.0, 9.0, 19.0] 6.0"] and traced == 1 and len(_stored(tmp_path)) == 1
    again, traced = _run(tmp_path, (4, 2, 1.0), (4, 2, 1.0))
    assert again == first * 2 and traced == 0  # read from disk, not traced
    plain, traced = _run(tmp_path, (4, 2, 1.0), cache=False)  # no JAX cache: equinox's filter_jit
    assert plain == first and traced == 1


@pytest.mark.slow
def test_a_new_shape_or_static_value_is_a_new_program(tmp_path):
    _run(tmp_path, (4, 2, 1.0))
    out, traced = _run(tmp_path, (5, 2, 1.0), (4, 3, 1.0), (4, 2, 1.0))
    assert traced == 2 and len(_stored(tmp_path)) == 3
    assert out == ["[1.0, 3.0, 9.0, 19.0, 33.0] 10.0", "[1.0, 3.0, 17.0, 55.0] 6.0", "[1.0, 3.0, 9.0, 19.0] 6.0"]
    shifted, traced = _run(tmp_path, (4, 2, 5.0))  # an array argument's value: the same program
    assert shifted == ["[5.0, 7.0, 13.0, 23.0] 6.0"] and traced == 0 and len(_stored(tmp_path)) == 3


@pytest.mark.slow
def test_a_damaged_program_is_traced_again_and_rewritten(tmp_path):
    want, _ = _run(tmp_path, (4, 2, 1.0))
    (path,) = _stored(tmp_path)
    path.write_bytes(path.read_bytes()[:100])
    out, traced = _run(tmp_path, (4, 2, 1.0))
    assert out == want and traced == 1 and path.stat().st_size > 100
    out, traced = _run(tmp_path, (4, 2, 1.0))
    assert out == want and traced == 0


@pytest.mark.slow
def test_an_unwritable_folder_only_costs_the_time(tmp_path):
    (tmp_path / "jax").mkdir()
    (tmp_path / "jax" / "exported").write_text("a file where the folder would go")
    out, traced = _run(tmp_path, (4, 2, 1.0), (4, 2, 1.0))
    assert out == ["[1.0, 3.0, 9.0, 19.0] 6.0"] * 2 and traced == 1


def test_only_a_tuple_of_arrays_can_be_stored(tmp_path):
    import jax
    import jax.numpy as jnp

    from jaxbody.persistent_jit import persistent_jit

    @persistent_jit
    def bad(x):
        return {"x": x}

    was = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    try:
        with pytest.raises(TypeError, match="tuple of arrays"):
            bad(jnp.ones(2))
    finally:
        jax.config.update("jax_compilation_cache_dir", was)
    if was is None:  # without JAX's cache: plain filter_jit, any output
        assert np.asarray(bad(jnp.ones(2))["x"]).tolist() == [1.0, 1.0]


def test_inside_another_transformation_it_is_traced_there(tmp_path):
    import jax
    import jax.numpy as jnp

    from jaxbody.persistent_jit import persistent_jit

    @persistent_jit
    def square(x):
        return (x * x,)

    was = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    try:
        grad = jax.grad(lambda x: square(x)[0].sum())(jnp.arange(3.0))
        batched = jax.vmap(lambda x: square(x)[0])(jnp.ones((2, 3)))
        direct = square(jnp.arange(3.0))[0]
    finally:
        jax.config.update("jax_compilation_cache_dir", was)
    assert np.asarray(grad).tolist() == [0.0, 2.0, 4.0] and batched.shape == (2, 3)
    assert np.asarray(direct).tolist() == [0.0, 1.0, 4.0]
    assert len(list((tmp_path / "exported").iterdir())) == 1  # only the direct call was stored


def test_what_no_key_can_name_is_plain_filter_jit(tmp_path):
    """A closure (what it captured is in no key), a static value known only by its address, jax.disable_jit:
    answered by filter_jit, nothing stored."""
    import jax
    import jax.numpy as jnp

    from jaxbody.persistent_jit import persistent_jit

    scale = 3.0

    @persistent_jit
    def captured(x):
        return (x * scale,)

    @persistent_jit
    def with_static(x, thing):
        return (x + 1.0,)

    was = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    try:
        assert np.asarray(captured(jnp.ones(2))[0]).tolist() == [3.0, 3.0]
        assert np.asarray(with_static(jnp.ones(2), object())[0]).tolist() == [2.0, 2.0]
        with jax.disable_jit():
            assert np.asarray(with_static(jnp.ones(2), 5)[0]).tolist() == [2.0, 2.0]
    finally:
        jax.config.update("jax_compilation_cache_dir", was)
    assert not (tmp_path / "exported").exists() or list((tmp_path / "exported").iterdir()) == []


def test_arrays_off_the_default_backend_are_plain_filter_jit(tmp_path, monkeypatch):
    """A stored program runs on the default backend: arrays on another device (here the CPU, with the default
    backend said to be a GPU) are answered by filter_jit, nothing stored, the same answer."""
    import jax
    import jax.numpy as jnp

    import jaxbody.persistent_jit as pj

    @pj.persistent_jit
    def double(x):
        return (x * 2.0,)

    was = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    try:
        assert pj._on_default_backend([jnp.ones(2), np.ones(2)])
        monkeypatch.setattr(pj.jax, "default_backend", lambda: "gpu")
        assert not pj._on_default_backend([jnp.ones(2)]) and pj._on_default_backend([np.ones(2)])
        assert np.asarray(double(jnp.ones(2))[0]).tolist() == [2.0, 2.0]
    finally:
        jax.config.update("jax_compilation_cache_dir", was)
    assert not (tmp_path / "exported").exists() or list((tmp_path / "exported").iterdir()) == []


def test_the_cache_environment_gives_another_process_the_folder_enable_gives_this_one(tmp_path, monkeypatch):
    from jaxbody.compilation_cache import MIN_COMPILE_SECONDS, environment, folder

    monkeypatch.setenv("JAXBODY_CACHE", str(tmp_path))
    assert folder() == tmp_path / "jax"
    env = dict(os.environ, **environment())
    code = ("import jax; print(jax.config.jax_compilation_cache_dir, "
            "jax.config.jax_persistent_cache_min_compile_time_secs)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.stdout.split() == [str(tmp_path / "jax"), str(MIN_COMPILE_SECONDS)]
    monkeypatch.setenv("JAXBODY_COMPILATION_CACHE", "0")
    assert environment() == {}

# Source on the offline CUDA host, in the project root, to make quadjax importable without network:
#   . tools/gpu_env.sh     (.whl/ holds the wheels of `make gpu-wheels`, run on a networked machine)
#   (or .whl-lean/ of `make gpu-wheels ARGS=--lean`, when it holds any: the set without the sweep)
_wheels=.whl; compgen -G ".whl-lean/*.whl" > /dev/null && _wheels=.whl-lean
python3 -m pip install -q --no-index --no-deps --no-compile --no-cache-dir --upgrade \
  --target /tmp/site "$_wheels"/*.whl || return 1
export PYTHONPATH=/tmp/site:$PWD PYTHONUNBUFFERED=1
# Brax 0.14.2 needs a shim on jax >= 0.11 (jax.device_put_replicated was removed); quadjax applies
# it (quadjax.env.brax_env.ensure_brax_compat).

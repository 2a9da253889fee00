#!/usr/bin/env bash
# CI checks that need packages the main test environment cannot hold (.ci/run calls this with
# the CI environment active):
#  1. pettingzoo at the floor that pyproject.toml declares, and at AgileRL's newest (< 1.27):
#     spin_envs imports and passes PettingZoo's parallel API test on every scenario. Only
#     pettingzoo itself is swapped (a --no-deps install in a folder put first on PYTHONPATH).
#  2. gymnasium at the floor that pyproject.toml declares (swapped the same way): every id
#     steps through spin_envs.make_vec, gymnasium.make_vec and gymnasium.make.
#  3. BenchMARL (pins torchrl < 0.12, the [train] extra torchrl 0.14) in a second virtual
#     environment with the [benchmarl] extra: pip check, then tests/benchmarl.
# Exits non-zero when any of these fails.
set -euo pipefail
cd "$(dirname "$0")/.."

# The declared floor of a dependency of the base package: floor NAME prints 1.24 for "NAME>=1.24,<2".
floor() {
    python - "$1" <<'EOF'
import sys
import tomllib

deps = tomllib.load(open("pyproject.toml", "rb"))["project"]["dependencies"]
(dep,) = [d for d in deps if d.startswith(sys.argv[1])]
print(dep.split(">=")[1].split(",")[0])
EOF
}

for version in "$(floor pettingzoo)" 1.26.1; do
    target=".venv-ci-pettingzoo/$version"
    python -m pip install --quiet --no-deps --target "$target" "pettingzoo==$version"
    PYTHONPATH="$target" python - "$version" <<'EOF'
import sys

import pettingzoo
from pettingzoo.test import parallel_api_test

import spin_envs

assert pettingzoo.__version__.startswith(sys.argv[1]), pettingzoo.__version__
for name in spin_envs.scenario_names():
    parallel_api_test(spin_envs.make(name, n_agents=4, max_cycles=20), num_cycles=25)
print(f"pettingzoo {pettingzoo.__version__}: import spin_envs and parallel_api_test passed")
EOF
done

version=$(floor gymnasium)
target=".venv-ci-gymnasium/$version"
python -m pip install --quiet --no-deps --target "$target" "gymnasium==$version"
PYTHONPATH="$target" python - "$version" <<'EOF'
import sys

import gymnasium

import spin_envs

assert gymnasium.__version__.startswith(sys.argv[1]), gymnasium.__version__
for env_id in spin_envs.REGISTRY:
    vec = spin_envs.make_vec(env_id, num_envs=2, n_agents=4, max_cycles=5)
    vec.reset(seed=0)
    for _ in range(6):  # through a truncation and its autoreset
        vec.step(vec.action_space.sample())
    gym_vec = gymnasium.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point", n_agents=4)
    gym_vec.reset(seed=0)
    gym_vec.step(gym_vec.action_space.sample())
    single = gymnasium.make(env_id, n_agents=4)
    single.reset(seed=0)
    single.step(single.action_space.sample())
print(f"gymnasium {gymnasium.__version__}: make_vec, gymnasium.make_vec and gymnasium.make step every id")
EOF

python3 -m venv .venv-ci-benchmarl
bm=.venv-ci-benchmarl/bin/python
"$bm" -m pip install --quiet --upgrade pip
"$bm" -m pip install --quiet "torch==2.13.0"  # as in .ci/run
"$bm" -m pip install --quiet -e ".[benchmarl]" pytest pytest-timeout
"$bm" -m pip check
OMP_NUM_THREADS=1 "$bm" -m pytest tests/benchmarl -q -p no:cacheprovider -o addopts="--import-mode=importlib" -rfE

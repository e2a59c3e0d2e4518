"""Where the tests find upe's built C++ tools: $ENV_VAR, else the CI build
(build-ci/gcc-native/examples/), else a developer's build/examples/."""

import os

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def find_tool(name: str, env_var: str):
    """The path of the executable `name`, or None when it is not built."""
    env = os.environ.get(env_var)
    if env:
        return env if os.path.isfile(env) else None
    for rel in ("build-ci/gcc-native/examples", "build/examples"):
        p = os.path.join(REPO, rel, name)
        if os.path.isfile(p) and os.access(p, os.X_OK):
            return p
    return None

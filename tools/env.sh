# Sourced by run-tests and run-demo: creates the pinned virtual environments on first use.

find_python() {  # find_python 3.13 -> path of a python3.13 (PATH first, then pyenv)
    local v=$1 p
    for p in "$(command -v "python$v" 2>/dev/null)" "$HOME"/.pyenv/versions/"$v"*/bin/python"$v"; do
        # pyenv's shims exist for every version but fail for those not selected: try each.
        if [ -n "$p" ] && [ -x "$p" ] && "$p" -c "" 2>/dev/null; then echo "$p"; return 0; fi
    done
    echo "error: Python $v not found (install it, e.g. with pyenv)" >&2
    return 1
}

ensure_venv() {  # ensure_venv DIR PYTHON_VERSION REQUIREMENTS
    local dir=$1 version=$2 requirements=$3 stamp
    stamp="$dir/.requirements"
    if [ -x "$dir/bin/python" ] && cmp -s "$requirements" "$stamp"; then return 0; fi
    echo "setting up $dir (Python $version, $requirements) ..." >&2
    rm -rf "$dir"
    "$(find_python "$version")" -m venv "$dir"
    "$dir/bin/python" -m pip install --quiet --disable-pip-version-check -r "$requirements"
    cp "$requirements" "$stamp"
}

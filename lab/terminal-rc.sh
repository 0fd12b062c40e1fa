# The lab's terminals (bash run.sh lab): bash reads this instead of ~/.bashrc. The user's
# ~/.bashrc first (it may put pyenv, conda or another python first on PATH), then the
# project's venv first on PATH again, so `python -m lmcore ...` and `lmcore ...` run.
if [ -f "$HOME/.bashrc" ]; then
    . "$HOME/.bashrc"
fi
if [ -n "${VIRTUAL_ENV:-}" ]; then
    export PATH="$VIRTUAL_ENV/bin:$PATH"
fi

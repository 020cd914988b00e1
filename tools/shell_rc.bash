# The rc file of `./fes shell`: the user's own ~/.bashrc first, then the workspace on top, so
# that `python` is the venv's whatever ~/.bashrc does (pyenv, conda, a PATH of its own).
# FES_ROOT is set by ./fes.
# shellcheck disable=SC1090,SC1091
[ -f "$HOME/.bashrc" ] && . "$HOME/.bashrc"
. "$FES_ROOT/.venv/bin/activate"
. "$FES_ROOT/install/setup.bash"
export CMAKE_PREFIX_PATH="$FES_ROOT/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
export AMENT_PREFIX_PATH="$AMENT_PREFIX_PATH:$FES_ROOT/.venv"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

# Some rc files change PATH again before every prompt (pyenv-virtualenv, conda hooks): put the
# venv back in front after them, each time.
_fes_venv_first() {
  case ":$PATH:" in
    ":$FES_ROOT/.venv/bin:"*) ;;
    *) PATH="$FES_ROOT/.venv/bin:$PATH"; hash -r ;;
  esac
}
# (an inherited PROMPT_COMMAND may already end in ';': strip it before adding ours)
_fes_previous_prompt="${PROMPT_COMMAND%%;}"
PROMPT_COMMAND="${_fes_previous_prompt:+$_fes_previous_prompt;}_fes_venv_first"
unset _fes_previous_prompt
hash -r

# Sourced by the bench scripts: `need COMMAND PACKAGE` installs Debian's
# PACKAGE when COMMAND is missing (as root), or stops with the command to
# run.
need() {
    command -v "$1" >/dev/null && return
    echo "== installing $2"
    [ "$(id -u)" -eq 0 ] || { echo "$1 is missing and this is not root: apt-get install $2" >&2; exit 1; }
    apt-get update -qq && apt-get install -y -qq "$2" >/dev/null
}

# The recipe of the cached Debian 13 (trixie) system that ci/debian13 builds with debootstrap.
# Sourced by ci/debian13. The cached system is rebuilt whenever the hash of this file and of the
# package list below changes (ci/debian13 keeps that hash in the system's /.cityseam-recipe).
#
# Measured on this 2-core machine (2025): debootstrap minbase 2 min 9 s, the packages 7 min.

SUITE=trixie
VARIANT=minbase
# what `make setup` installs on trixie (the Makefile's list), plus what running it needs
# shellcheck disable=SC2034  # used by ci/debian13
EXTRA_PACKAGES="make ca-certificates git"

# recipe_packages: the Debian packages installed after debootstrap, one line
recipe_packages() {
    echo "$(make -s -C "$CLONE" apt-list CODENAME="$SUITE") $EXTRA_PACKAGES"
}

# recipe_install ROOT: install the packages into the debootstrap'd ROOT (run inside ci/debian13's
# private mount namespace, with /proc, /dev and /sys mounted in ROOT)
recipe_install() {
    local root=$1
    # shellcheck disable=SC2046  # the package list is split into words on purpose
    chroot "$root" env DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends \
        $(recipe_packages)
    chroot "$root" apt-get clean
}

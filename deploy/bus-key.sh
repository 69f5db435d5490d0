# Sourced by the deploy scripts: the bus key every service seals with. TETHER_BUS_KEY if set,
# else ~/.config/tether/bus.key (made on first use, mode 0600). Says where it is.
#   . deploy/bus-key.sh   (needs $build)
export TETHER_BUS_KEY=${TETHER_BUS_KEY:-${XDG_CONFIG_HOME:-$HOME/.config}/tether/bus.key}
"$build/bin/tether-keys" generate --if-missing "$TETHER_BUS_KEY" || exit 2
echo "bus: sealed with the key in $TETHER_BUS_KEY (tether-keys show/rotate; keep it mode 0600)" >&2

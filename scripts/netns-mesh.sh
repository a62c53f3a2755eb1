#!/usr/bin/env bash
# netns-mesh.sh: a small network of hosts made of Linux network namespaces, for running
# mesh nodes as if on separate machines, and for breaking that network on purpose.
# Root only. Everything it makes is named PREFIX-*, lives in namespaces it creates, and
# goes away with `down`; nothing touches the host's own interfaces or routes.
#
#   netns-mesh.sh up K            hosts h0..h(K-1) and an observer host obs, each with
#                                 eth0 on one bridge (in namespace PREFIX-sw), 10.77.0.0/24,
#                                 multicast routed to eth0 (zenoh scouting works)
#   netns-mesh.sh exec HOST CMD.. run CMD inside HOST (h0, obs, ...)
#   netns-mesh.sh cut HOST        HOST's link down: it is cut off from every other host
#   netns-mesh.sh heal HOST       its link up again
#   netns-mesh.sh cut-pair A B    A and B drop each other's traffic (blackhole routes);
#                                 both still reach everyone else
#   netns-mesh.sh heal-pair A B   undo cut-pair
#   netns-mesh.sh loss PCT        every host drops PCT % of the packets it sends (nftables)
#   netns-mesh.sh delay MS        every host delays what it sends by MS ms: tc netem, or
#                                 where the kernel has no netem, an NFQUEUE rule and the
#                                 net-delay program in each host ($NET_DELAY, or
#                                 net-delay on PATH; `cargo build -p mesh-tests`), which
#                                 on `clear` writes what it held to
#                                 $NET_DELAY_REPORTS/HOST.json if that is set
#   netns-mesh.sh clear           remove loss and delay everywhere
#   netns-mesh.sh addr HOST       print HOST's address
#   netns-mesh.sh down            kill every process in PREFIX-* namespaces, delete them
#
# PREFIX defaults to rmesh; set it to run several networks side by side.
set -euo pipefail
prefix="${PREFIX:-rmesh}"
sw="$prefix-sw"

ns() { echo "$prefix-$1"; }

addr() {
    case "$1" in
        obs) echo 10.77.0.200 ;;
        h*) echo "10.77.0.$((${1#h} + 1))" ;;
        *) echo "unknown host $1" >&2; exit 2 ;;
    esac
}

hosts() { ip netns list | awk '{print $1}' | grep -E "^$prefix-(h[0-9]+|obs)$" | sed "s/^$prefix-//" || true; }

add_host() {
    local h="$1" n
    n="$(ns "$h")"
    ip netns add "$n"
    # The pair is made inside the namespaces, never in the host's own.
    ip link add eth0 netns "$n" type veth peer name "$h" netns "$sw"
    ip -n "$n" addr add "$(addr "$h")/24" dev eth0
    ip -n "$n" link set lo up
    ip -n "$n" link set eth0 up
    ip -n "$n" route replace 224.0.0.0/4 dev eth0
    ip -n "$sw" link set "$h" master br0
    ip -n "$sw" link set "$h" up
}

# Undoes the NFQUEUE delay in namespace $1: the rule first (new packets pass), then
# net-delay, which lets the packets it holds go when it stops (waited for, up to 2 s, so
# its report is written when this returns).
stop_delay() {
    local n="$1" pid i
    while ip netns exec "$n" iptables -D OUTPUT -o eth0 -j NFQUEUE --queue-num 0 2>/dev/null; do :; done
    for pid in $(ip netns pids "$n" 2>/dev/null || true); do
        if [ "$(cat "/proc/$pid/comm" 2>/dev/null)" = net-delay ]; then
            kill "$pid" 2>/dev/null || true
            for i in $(seq 20); do [ -e "/proc/$pid" ] || break; sleep 0.1; done
        fi
    done
}

case "${1:-}" in
    up)
        k="${2:?up K}"
        ip netns add "$sw"
        ip -n "$sw" link add br0 type bridge
        ip -n "$sw" link set br0 up
        for i in $(seq 0 $((k - 1))); do add_host "h$i"; done
        add_host obs
        ;;
    exec)
        h="${2:?exec HOST CMD...}"
        shift 2
        exec ip netns exec "$(ns "$h")" "$@"
        ;;
    cut)
        ip -n "$(ns "${2:?cut HOST}")" link set eth0 down
        ;;
    heal)
        n="$(ns "${2:?heal HOST}")"
        ip -n "$n" link set eth0 up
        # A link going down takes its routes with it.
        ip -n "$n" route replace 224.0.0.0/4 dev eth0
        ;;
    cut-pair)
        a="${2:?cut-pair A B}" b="${3:?cut-pair A B}"
        ip -n "$(ns "$a")" route add blackhole "$(addr "$b")/32"
        ip -n "$(ns "$b")" route add blackhole "$(addr "$a")/32"
        ;;
    heal-pair)
        a="${2:?heal-pair A B}" b="${3:?heal-pair A B}"
        ip -n "$(ns "$a")" route del blackhole "$(addr "$b")/32"
        ip -n "$(ns "$b")" route del blackhole "$(addr "$a")/32"
        ;;
    loss)
        pct="${2:?loss PCT}"
        command -v nft >/dev/null || { echo "loss needs nft (apt-get install nftables)" >&2; exit 3; }
        for h in $(hosts); do
            ip netns exec "$(ns "$h")" nft -f - <<NFT
table inet rmesh_loss
delete table inet rmesh_loss
table inet rmesh_loss {
    chain out {
        type filter hook output priority 0; policy accept;
        oifname "eth0" numgen random mod 100 < $pct drop
    }
}
NFT
        done
        ;;
    delay)
        ms="${2:?delay MS}"
        for h in $(hosts); do
            n="$(ns "$h")"
            if tc -n "$n" qdisc replace dev eth0 root netem delay "${ms}ms" 2>/dev/null; then
                continue
            fi
            # No netem: every packet out of eth0 goes to queue 0, where net-delay holds it.
            delayer="${NET_DELAY:-$(command -v net-delay || true)}"
            if [ -z "$delayer" ] || [ ! -x "$delayer" ]; then
                echo "delay needs tc netem (CONFIG_NET_SCH_NETEM) or the net-delay program (set NET_DELAY)" >&2
                exit 3
            fi
            command -v iptables >/dev/null || { echo "delay without netem needs iptables" >&2; exit 3; }
            stop_delay "$n"
            report=()
            if [ -n "${NET_DELAY_REPORTS:-}" ]; then
                mkdir -p "$NET_DELAY_REPORTS"
                report=(--report "$NET_DELAY_REPORTS/$h.json")
            fi
            ip netns exec "$n" "$delayer" --queue 0 --delay-ms "$ms" "${report[@]}" >/dev/null 2>&1 &
            ip netns exec "$n" iptables -A OUTPUT -o eth0 -j NFQUEUE --queue-num 0
        done
        ;;
    clear)
        for h in $(hosts); do
            tc -n "$(ns "$h")" qdisc del dev eth0 root 2>/dev/null || true
            stop_delay "$(ns "$h")"
            ip netns exec "$(ns "$h")" nft delete table inet rmesh_loss 2>/dev/null || true
        done
        ;;
    addr)
        addr "${2:?addr HOST}"
        ;;
    down)
        for n in $(ip netns list | awk '{print $1}' | grep -E "^$prefix-" || true); do
            pids="$(ip netns pids "$n" 2>/dev/null || true)"
            if [ -n "$pids" ]; then kill -9 $pids 2>/dev/null || true; fi
            ip netns del "$n" 2>/dev/null || true
        done
        ;;
    *)
        sed -n '2,27p' "$0" | sed 's/^# \{0,1\}//'
        exit 2
        ;;
esac

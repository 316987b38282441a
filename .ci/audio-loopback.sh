# A real audio path on a machine without a sound card: a PulseAudio server
# (user mode, no config file) with a float32 null sink named `loop`, whose
# monitor `loop.monitor` is the default capture source. What is played to
# the default output comes back, bit-exact, on the default input.
#
# Source it, then call the functions (bash):
#
#     . .ci/audio-loopback.sh
#     audio_loopback_up          # exports PULSE_SERVER & co, sets PULSE_PID
#     cargo test --features audio --test audio -- --test-threads=1
#     audio_loopback_down        # kills PULSE_PID (only that process)
#
# Facts behind each flag: ../shared/notes/audio-loopback.md (measured on a
# Debian 12 container). Needs: pulseaudio libasound2-plugins (and
# libasound2-dev pkg-config to build the `audio` feature).

PULSE_PID=""
PULSE_DIR=""

audio_loopback_up() {
    PULSE_DIR="$(mktemp -d)"
    export PULSE_SERVER="unix:$PULSE_DIR/native"
    export PULSE_RUNTIME_PATH="$PULSE_DIR"
    export PULSE_STATE_PATH="$PULSE_DIR"
    # -n: no default.pa, so every module is loaded here. The silent
    # null-source looped into the sink keeps the sink rendering in small
    # blocks (otherwise it renders 2 s blocks and a stream's first audio
    # appears after a random 0.3-2 s).
    pulseaudio --daemonize=no -n --exit-idle-time=-1 --use-pid-file=no \
        --realtime=no --high-priority=no \
        -L "module-native-protocol-unix socket=$PULSE_DIR/native auth-anonymous=1" \
        -L "module-null-sink sink_name=loop format=float32le rate=48000 channels=2" \
        -L "module-null-source source_name=silence format=float32le rate=48000 channels=2" \
        -L "module-loopback source=silence sink=loop latency_msec=20" \
        >"$PULSE_DIR/pulseaudio.log" 2>&1 &
    PULSE_PID=$!
    local i
    for i in $(seq 1 200); do
        if pactl info >/dev/null 2>&1; then
            break
        fi
        if ! kill -0 "$PULSE_PID" 2>/dev/null; then
            echo "pulseaudio exited during start-up:" >&2
            cat "$PULSE_DIR/pulseaudio.log" >&2
            return 1
        fi
        sleep 0.05
    done
    if ! pactl info >/dev/null 2>&1; then
        echo "pulseaudio did not answer within 10 s" >&2
        return 1
    fi
    pactl set-default-sink loop
    pactl set-default-source loop.monitor
    sleep 2.2
    echo "pulseaudio up: pid $PULSE_PID, $PULSE_SERVER"
}

audio_loopback_down() {
    if [ -n "$PULSE_PID" ]; then
        kill "$PULSE_PID" 2>/dev/null || true
        wait "$PULSE_PID" 2>/dev/null || true
        PULSE_PID=""
    fi
    if [ -n "$PULSE_DIR" ]; then
        rm -rf "$PULSE_DIR"
        PULSE_DIR=""
    fi
}

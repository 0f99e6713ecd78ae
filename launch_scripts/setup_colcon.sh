#!/usr/bin/env bash
# msgs/l04_msgs built by colcon from PyPI's ROS 2 Kilted wheels alone (no ROS install), into
# the ROS 2 peer's venv (launch_scripts/setup_ros2_peer.sh first), so rclpy there imports
# l04_msgs.msg like on a ROS machine. Rebuilt only when msgs/l04_msgs changes.
#   eval "$(launch_scripts/setup_colcon.sh --env)"   # then: python -c "import l04_msgs.msg"
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv/ros2-peer"
ws="$root/.venv/l04_msgs_ws"
install="$ws/install"
site="$install/lib/python3.11/site-packages"
if [[ "${1:-}" == "--env" ]]; then
    # The generated Python needs both before Python starts (the wheels' .pth re-execs it).
    echo "export PYTHONPATH=$site\${PYTHONPATH:+:\$PYTHONPATH} LD_LIBRARY_PATH=$install/lib\${LD_LIBRARY_PATH:+:\$LD_LIBRARY_PATH}"
    exit 0
fi
[[ -x "$venv/bin/python" ]] || { echo "setup_colcon: $venv is missing: run launch_scripts/setup_ros2_peer.sh first" >&2; exit 1; }

if ! "$venv/bin/python" -c "import colcon_core, rosidl_adapter" 2>/dev/null || [[ ! -x "$venv/bin/cmake" ]]; then
    echo "setup_colcon: installing colcon and the rosidl generators into $venv" >&2
    "$venv/bin/pip" install --quiet --disable-pip-version-check \
        cmake==4.4.4 colcon-common-extensions==0.3.0 empy==4.2.1 lark-parser==0.12.0 \
        ros-kilted-ament-cmake==2.7.3 ros-kilted-rosidl-default-generators==1.7.1 ros-kilted-rosidl-default-runtime==1.7.1 \
        ros-kilted-ament-package==0.17.2 ros-kilted-ament-cmake-include-directories==2.7.3 \
        ros-kilted-rosidl-core-generators==0.3.1 ros-kilted-ament-cmake-ros-core==0.14.5
    # Ten msg wheels name their builder's Python and numpy include dirs, which CMake rejects:
    # point them at this venv's.
    py_include="$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
    np_include="$("$venv/bin/python" -c 'import numpy; print(numpy.get_include())')"
    find "$venv/share" -name '*__rosidl_generator_pyExport.cmake' -print0 |
        xargs -0 -r sed -i -E \
            -e "s#/opt/python/cp311-cp311/include/python3.11#$py_include#g" \
            -e "s#/[^;\"]*/numpy/(_core|core)/include#$np_include#g"
fi

stamp="$ws/source.sha256"
sum="$(cd "$root/msgs/l04_msgs" && find . -type f -print0 | sort -z | xargs -0 sha256sum | sha256sum | cut -d' ' -f1)"
if [[ ! -f "$site/l04_msgs/msg/__init__.py" || "$(cat "$stamp" 2>/dev/null)" != "$sum" ]]; then
    echo "setup_colcon: colcon build of msgs/l04_msgs" >&2
    rm -rf "$ws"
    mkdir -p "$ws"
    (
        cd "$ws"
        # shellcheck disable=SC1091
        source "$venv/bin/activate"
        AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv" \
            colcon --log-base "$ws/log" build --base-paths "$root/msgs/l04_msgs" --packages-select l04_msgs \
            --merge-install --build-base "$ws/build" --install-base "$install" \
            --event-handlers console_cohesion- summary- >"$ws/build.log" 2>&1 ||
            { tail -n 40 "$ws/build.log" >&2; exit 1; }
    )
    echo "$sum" >"$stamp"
fi
echo "setup_colcon: l04_msgs built in $install" >&2

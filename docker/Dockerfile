# heeltoe on the official ROS 2 Jazzy image: ROS packages from apt, the rest from pip.
# Not tested on the development machines (they have no Docker engine).
#   docker build -f docker/Dockerfile -t heeltoe .
#   docker run --rm -it --shm-size=1g heeltoe ros2 run heeltoe_planner planner_node
# (--shm-size: under heeltoe's scripts, fastdds_profile.xml gives each process a 32 MB shm segment)
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-c"]
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-scipy python3-sympy python3-numba python3-matplotlib python3-yaml \
        ros-jazzy-common-interfaces ros-jazzy-std-srvs ros-jazzy-launch-ros \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/heeltoe
# Debian's Python is externally managed; the pip-only dependencies and their pins come from
# requirements/not-in-apt.txt, the one place they are pinned. numpy, scipy, sympy, numba and
# matplotlib are Ubuntu's (apt above): the ROS message extensions are built against its numpy.
COPY requirements/not-in-apt.txt requirements/not-in-apt.txt
RUN pip3 install --no-cache-dir --break-system-packages -r requirements/not-in-apt.txt

COPY heeltoe_msgs src/heeltoe_msgs
COPY heeltoe_ros src/heeltoe_ros
COPY heeltoe_planner src/heeltoe_planner
COPY heeltoe_dynamics src/heeltoe_dynamics
COPY heeltoe_patterns src/heeltoe_patterns
COPY heeltoe_recording src/heeltoe_recording
COPY heeltoe_optimizer src/heeltoe_optimizer
COPY heeltoe_bringup src/heeltoe_bringup
RUN apt-get update && source /opt/ros/jazzy/setup.bash && rosdep update --rosdistro jazzy \
    && rosdep install --from-paths src --ignore-src -y --rosdistro jazzy \
    && rm -rf /var/lib/apt/lists/*
RUN source /opt/ros/jazzy/setup.bash && colcon build --cmake-args -DBUILD_TESTING=OFF

RUN echo 'source /opt/ros/jazzy/setup.bash && source /opt/heeltoe/install/setup.bash' >> /root/.bashrc
ENTRYPOINT ["/bin/bash", "-c", "source /opt/ros/jazzy/setup.bash && source /opt/heeltoe/install/setup.bash && exec \"$@\"", "--"]
CMD ["bash"]

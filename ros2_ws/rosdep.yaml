# rosdep rules for the PyPI packages our manifests depend on that ros/rosdistro's
# rosdep/python.yaml does not define (checked 2026-12-21). Versions: requirements.txt.
# Use:  echo "yaml file://$PWD/ros2_ws/rosdep.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-aps.list
#       rosdep update && rosdep install --from-paths ros2_ws/src --ignore-src -y
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-clarabel-pip:
  debian:
    pip:
      packages: [clarabel]
  ubuntu:
    pip:
      packages: [clarabel]
python3-daqp-pip:
  debian:
    pip:
      packages: [daqp]
  ubuntu:
    pip:
      packages: [daqp]
python3-highspy-pip:
  debian:
    pip:
      packages: [highspy]
  ubuntu:
    pip:
      packages: [highspy]
python3-simglucose-pip:
  debian:
    pip:
      packages: [simglucose]
  ubuntu:
    pip:
      packages: [simglucose]
python3-dask-distributed-pip:
  debian:
    pip:
      packages: [dask, distributed]
  ubuntu:
    pip:
      packages: [dask, distributed]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-polytope-pip:
  debian:
    pip:
      packages: [polytope]
  ubuntu:
    pip:
      packages: [polytope]
python3-zstandard-pip:
  debian:
    pip:
      packages: [zstandard]
  ubuntu:
    pip:
      packages: [zstandard]
python3-lz4-pip:
  debian:
    pip:
      packages: [lz4]
  ubuntu:
    pip:
      packages: [lz4]

"""Video -> keypoints: cameras and calibration, keypoint files, marker tracking, triangulation,
and the MuJoCo ground-truth render rig. Modules import OpenCV, h5py and MuJoCo only inside the
functions that need them; import the submodules directly (nothing is re-exported here)."""

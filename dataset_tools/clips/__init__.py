"""The clip: its type (``clip``), its MCAP layout in the ROS 2 profile (``mcap_io`` reads and writes
it, ``mcap_frames`` writes the per-frame messages, ``mcap_scan`` reads MCAP records, ``cdr`` the
ROS 2 CDR encoding), its checks (``validate``, ``plausibility``), its summary (``summary``) and the
one way a converter writes it (``output``). ``from dataset_tools import Clip, load_clip, save_clip``
is the public entry."""

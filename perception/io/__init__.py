"""Reading real sensor data: PCD, PLY, XYZ/CSV files, ROS bags, Velodyne packets."""

from perception.io.bag import BagCloud, read_bag_clouds
from perception.io.load import drop_nonfinite, load_cloud
from perception.io.pcd import encode_pcd, read_pcd
from perception.io.ply import encode_ply, read_ply
from perception.io.pointcloud2 import decode_pointcloud2
from perception.io.velodyne import Vlp16Decoder, decode_vlp16_packets
from perception.io.xyz import read_xyz

__all__ = ["BagCloud", "Vlp16Decoder", "decode_pointcloud2", "decode_vlp16_packets", "drop_nonfinite",
           "encode_pcd", "encode_ply", "load_cloud", "read_bag_clouds", "read_pcd", "read_ply", "read_xyz"]

lidar_pose: [0, 0, 5.5, 0, 90, 0]
RSU: true

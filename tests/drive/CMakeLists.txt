codiff_test(tracker_test SOURCES tracker_test.cpp LIBS codiff_drive)

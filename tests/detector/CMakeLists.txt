codiff_test(pillars_test SOURCES pillars_test.cpp LIBS codiff_detector)
codiff_test(center_head_test SOURCES center_head_test.cpp LIBS codiff_detector)
codiff_test(detector_test SOURCES detector_test.cpp LIBS codiff_detector
            EXTENDED Detector.TinyModelLearnsAHandfulOfFrames)
codiff_test(detector_config_test SOURCES detector_config_test.cpp LIBS codiff_detector)

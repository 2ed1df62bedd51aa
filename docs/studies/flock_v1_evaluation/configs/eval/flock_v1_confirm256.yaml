# Third confirmation of configs/eval/flock_v1.yaml's verdict, fixed (and committed) before it
# ran, on 256 fresh seeds per size (1000-1255; never used before). The test is the one of
# docs/studies/flock_v1_evaluation/configs/eval/flock_v1_confirm64.yaml: the reference (marginal lam = 0.01) against the best
# linear law of the first evaluation (g = 0.1), same task, sizes and episodes.
#
# Why g = 0.1 stands for "the best linear g": a parabola in log10(g) through the first
# evaluation's three best linear laws (g = 0.03, 0.1, 0.3: 0.346, 0.363, 0.337) peaks at
# g = 0.09, 0.0003 above g = 0.1 -- far below the seed noise of this run.
#
# The statistic, chosen before the run: the difference of the size-averaged rewards with its
# seed noise PAIRED BY SEED (`paired by seed` in baselines.md). Every seed fixes the noise
# stream and the warm start's seed for both controllers (common random numbers); in the
# 64-seed run the two rewards of a seed correlated at 0.53 (N = 27) and 0.30 (64 x 4 x 4),
# and the per-seed differences had standard deviations 0.047 and 0.095. With 256 seeds that
# gives a standard error near 0.0033: the >= 5 sigma target of the frontier work is met if
# the margin holds at >= 0.017 (the 64-seed run measured +0.021 +- 0.0076 unpaired). The
# unpaired figure is reported beside it. The verdict is reported whatever it says; this run
# is not pooled with the earlier ones (optional stopping would inflate the significance).
#
# batch: 32 steps 32 episodes of N = 27 in lock step (bitwise the records of one at a time;
# 64 x 4 x 4 runs one at a time, batch_max_n). About an hour on 2 cores.
#   flockenv evaluate docs/studies/flock_v1_evaluation/configs/eval/flock_v1_confirm256.yaml
task: flock_v1
env:
  features: []
  corr_method: exact
controllers:
  - {name: linear, g: 1.0e-1}
  - {name: marginal, lam: 1.0e-2}
sizes:
  - 3
  - [64, 4, 4]
seeds: [1000, 1001, 1002, 1003, 1004, 1005, 1006, 1007, 1008, 1009, 1010, 1011, 1012, 1013, 1014, 1015, 1016, 1017, 1018, 1019, 1020, 1021, 1022, 1023, 1024, 1025, 1026, 1027, 1028, 1029, 1030, 1031, 1032, 1033, 1034, 1035, 1036, 1037, 1038, 1039, 1040, 1041, 1042, 1043, 1044, 1045, 1046, 1047, 1048, 1049, 1050, 1051, 1052, 1053, 1054, 1055, 1056, 1057, 1058, 1059, 1060, 1061, 1062, 1063, 1064, 1065, 1066, 1067, 1068, 1069, 1070, 1071, 1072, 1073, 1074, 1075, 1076, 1077, 1078, 1079, 1080, 1081, 1082, 1083, 1084, 1085, 1086, 1087, 1088, 1089, 1090, 1091, 1092, 1093, 1094, 1095, 1096, 1097, 1098, 1099, 1100, 1101, 1102, 1103, 1104, 1105, 1106, 1107, 1108, 1109, 1110, 1111, 1112, 1113, 1114, 1115, 1116, 1117, 1118, 1119, 1120, 1121, 1122, 1123, 1124, 1125, 1126, 1127, 1128, 1129, 1130, 1131, 1132, 1133, 1134, 1135, 1136, 1137, 1138, 1139, 1140, 1141, 1142, 1143, 1144, 1145, 1146, 1147, 1148, 1149, 1150, 1151, 1152, 1153, 1154, 1155, 1156, 1157, 1158, 1159, 1160, 1161, 1162, 1163, 1164, 1165, 1166, 1167, 1168, 1169, 1170, 1171, 1172, 1173, 1174, 1175, 1176, 1177, 1178, 1179, 1180, 1181, 1182, 1183, 1184, 1185, 1186, 1187, 1188, 1189, 1190, 1191, 1192, 1193, 1194, 1195, 1196, 1197, 1198, 1199, 1200, 1201, 1202, 1203, 1204, 1205, 1206, 1207, 1208, 1209, 1210, 1211, 1212, 1213, 1214, 1215, 1216, 1217, 1218, 1219, 1220, 1221, 1222, 1223, 1224, 1225, 1226, 1227, 1228, 1229, 1230, 1231, 1232, 1233, 1234, 1235, 1236, 1237, 1238, 1239, 1240, 1241, 1242, 1243, 1244, 1245, 1246, 1247, 1248, 1249, 1250, 1251, 1252, 1253, 1254, 1255]
episode:
  min_steps: 20000
  max_steps: 200000
  particle_steps: 2.05e+7
thermalize:
  min_time: 100.0
  marginal_time: 200.0
  relax_factor: 3.0
  max_particle_steps: 3.0e+7
workers: 2
threads_per_worker: 1
batch: 32
batch_max_n: 256
output: runs/eval/flock_v1_confirm256
cache_dir: null
reference: marginal lam=0.01

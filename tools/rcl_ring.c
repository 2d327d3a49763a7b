/* The bare ring of bench_ring.py, written against rcl's C API instead of rclpy: N hops of a
 * 3-joint sensor_msgs/JointState in one process (one publish and one take per hop, no control
 * code), started at 1 kHz from an absolute-deadline sleep, same QoS as the graph (reliable, keep
 * last 10). Prints one JSON line: rate, loop latency percentiles, CPU of the process in cores.
 * It measures what the transport costs without Python (issue 14, option (b)); it is not part of
 * the package. Build and run: tools/rcl_ring.sh HOPS SECONDS (after `make setup`).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <sys/resource.h>

#include <rcl/rcl.h>
#include <rcl/error_handling.h>
#include <rosidl_runtime_c/string_functions.h>
#include <rosidl_runtime_c/primitives_sequence_functions.h>
#include <sensor_msgs/msg/joint_state.h>

#define CHECK(x) do { rcl_ret_t r_ = (x); if (r_ != RCL_RET_OK) { \
  fprintf(stderr, "%s failed: %s\n", #x, rcl_get_error_string().str); exit(1); } } while (0)
#define MAX_HOPS 32

static double now_s(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double cpu_s(void) {
  struct rusage ru;
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_utime.tv_sec + 1e-6 * ru.ru_utime.tv_usec + ru.ru_stime.tv_sec + 1e-6 * ru.ru_stime.tv_usec;
}

static int cmp(const void *a, const void *b) {
  double x = *(const double *)a, y = *(const double *)b;
  return (x > y) - (x < y);
}

int main(int argc, char **argv) {
  int n = argc > 1 ? atoi(argv[1]) : 7;
  double seconds = argc > 2 ? atof(argv[2]) : 5.0;
  if (n < 1 || n > MAX_HOPS) { fprintf(stderr, "hops must be 1..%d\n", MAX_HOPS); return 2; }
  rcl_allocator_t alloc = rcl_get_default_allocator();
  rcl_init_options_t opts = rcl_get_zero_initialized_init_options();
  CHECK(rcl_init_options_init(&opts, alloc));
  rcl_context_t ctx = rcl_get_zero_initialized_context();
  CHECK(rcl_init(argc, (const char *const *)argv, &opts, &ctx));
  rcl_node_t node = rcl_get_zero_initialized_node();
  rcl_node_options_t nopts = rcl_node_get_default_options();
  CHECK(rcl_node_init(&node, "rcl_ring", "", &ctx, &nopts));

  const rosidl_message_type_support_t *ts = ROSIDL_GET_MSG_TYPE_SUPPORT(sensor_msgs, msg, JointState);
  rmw_qos_profile_t qos = rmw_qos_profile_default;
  qos.reliability = RMW_QOS_POLICY_RELIABILITY_RELIABLE;
  qos.history = RMW_QOS_POLICY_HISTORY_KEEP_LAST;
  qos.depth = 10;
  rcl_publisher_t pubs[MAX_HOPS];
  rcl_subscription_t subs[MAX_HOPS];
  for (int i = 0; i < n; ++i) {
    char topic[64];
    snprintf(topic, sizeof topic, "/rcl_ring/hop%d", i);
    pubs[i] = rcl_get_zero_initialized_publisher();
    rcl_publisher_options_t po = rcl_publisher_get_default_options();
    po.qos = qos;
    CHECK(rcl_publisher_init(&pubs[i], &node, ts, topic, &po));
    subs[i] = rcl_get_zero_initialized_subscription();
    rcl_subscription_options_t so = rcl_subscription_get_default_options();
    so.qos = qos;
    CHECK(rcl_subscription_init(&subs[i], &node, ts, topic, &so));
  }
  rcl_wait_set_t ws = rcl_get_zero_initialized_wait_set();
  CHECK(rcl_wait_set_init(&ws, n, 0, 0, 0, 0, 0, &ctx, alloc));

  sensor_msgs__msg__JointState msg, in;
  sensor_msgs__msg__JointState__init(&msg);
  sensor_msgs__msg__JointState__init(&in);
  rosidl_runtime_c__String__Sequence__init(&msg.name, 3);
  rosidl_runtime_c__String__assign(&msg.name.data[0], "ankle");
  rosidl_runtime_c__String__assign(&msg.name.data[1], "knee");
  rosidl_runtime_c__String__assign(&msg.name.data[2], "hip");
  rosidl_runtime_c__double__Sequence__init(&msg.position, 3);
  rosidl_runtime_c__double__Sequence__init(&msg.velocity, 3);
  rosidl_runtime_c__double__Sequence__init(&msg.effort, 3);

  /* discovery: every publisher matched to its subscription */
  double t0 = now_s();
  for (;;) {
    int ready = 1;
    for (int i = 0; i < n; ++i) {
      size_t count = 0;
      CHECK(rcl_publisher_get_subscription_count(&pubs[i], &count));
      ready = ready && count >= 1;
    }
    if (ready) break;
    if (now_s() - t0 > 30) { printf("{\"error\": \"ring not connected\"}\n"); return 1; }
    struct timespec d = {0, 50000000};
    nanosleep(&d, NULL);
  }
  struct timespec settle = {1, 0};
  nanosleep(&settle, NULL);

  int max_loops = (int)(seconds * 1000) + 10, loops = 0, lost = 0;
  double *lat = malloc(sizeof(double) * max_loops);
  struct timespec next;
  clock_gettime(CLOCK_MONOTONIC, &next);
  double c0 = cpu_s(), w0 = now_s();
  while (loops < max_loops && now_s() - w0 < seconds) {
    next.tv_nsec += 1000000;
    if (next.tv_nsec >= 1000000000) { next.tv_nsec -= 1000000000; next.tv_sec += 1; }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
    double t_send = now_s();
    msg.header.stamp.nanosec = (uint32_t)loops;
    CHECK(rcl_publish(&pubs[0], &msg, NULL));
    int hop = 0;  /* the message is on hop `hop`; forward it until it has gone round */
    while (hop < n) {
      CHECK(rcl_wait_set_clear(&ws));
      CHECK(rcl_wait_set_add_subscription(&ws, &subs[hop], NULL));
      rcl_ret_t w = rcl_wait(&ws, RCL_MS_TO_NS(100));
      if (w == RCL_RET_TIMEOUT) { ++lost; break; }
      if (w != RCL_RET_OK) CHECK(w);
      rmw_message_info_t info;
      rcl_ret_t t = rcl_take(&subs[hop], &in, &info, NULL);
      if (t == RCL_RET_SUBSCRIPTION_TAKE_FAILED) continue;
      CHECK(t);
      ++hop;
      if (hop < n) CHECK(rcl_publish(&pubs[hop], &in, NULL));
    }
    if (hop == n) lat[loops] = now_s() - t_send;
    else lat[loops] = -1.0;
    ++loops;
  }
  double wall = now_s() - w0, cpu = cpu_s() - c0;
  int m = 0;
  for (int i = 0; i < loops; ++i) if (lat[i] >= 0) lat[m++] = lat[i];
  qsort(lat, m, sizeof(double), cmp);
  printf("{\"hops\": %d, \"sent\": %d, \"returned\": %d, \"lost\": %d, \"rate_hz\": %.1f, \"loop_ms_p50\": %.4f, "
         "\"loop_ms_p99\": %.4f, \"loop_ms_max\": %.4f, \"cpu_cores_process0\": %.4f}\n",
         n, loops, m, lost, loops / wall, m ? 1e3 * lat[m / 2] : -1.0, m ? 1e3 * lat[(int)(0.99 * (m - 1))] : -1.0,
         m ? 1e3 * lat[m - 1] : -1.0, cpu / wall);
  free(lat);
  return 0;
}

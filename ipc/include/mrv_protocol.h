/*
 * mrv-swarm wire protocol: the messages of ipc/src/msg.rs as C structs.
 *
 * Every message is #[repr(C)] in Rust, little endian, with explicit padding; this header is
 * kept equal to the Rust layout by tests/protocol.rs, which compiles it with _Static_assert on
 * every size and offset. See docs/protocol.md for the services, the handshake and the rules.
 */
#ifndef MRV_PROTOCOL_H
#define MRV_PROTOCOL_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* The protocol version this header describes: Header.protocol and the spec's "protocol". */
#define MRV_PROTOCOL_VERSION 5u

/* Header.sender of the world. */
#define MRV_WORLD_ID UINT32_MAX
/* SensorSample.wake_after when the world polls and needs no wake-up. */
#define MRV_NO_WAKE (UINT32_MAX - 1u)
/* Neighbour observations in a sample (the valid ones are at the front). */
#define MRV_MAX_NEIGHBOURS 64

/* Header.kind */
enum mrv_kind {
    MRV_KIND_SENSORS = 1, /* world -> agent: one tick's sensor sample */
    MRV_KIND_STOP = 2,    /* world -> agent: the run is over; exit */
    MRV_KIND_ORDER = 3,   /* world -> its Zenoh bridge only: a planned fault on a remote agent */
    MRV_KIND_COMMAND = 16, /* agent -> world: one tick's command */
    MRV_KIND_HELLO = 17,  /* agent -> world: announces the agent */
    MRV_KIND_GONE = 18    /* a Zenoh bridge -> world only: a remote agent's process ended */
};

/* SensorSample.flags */
#define MRV_SENSOR_ODOMETRY (1u << 0)
#define MRV_SENSOR_FIX (1u << 1)
#define MRV_SENSOR_FIX_POSITION (1u << 2)
#define MRV_SENSOR_FIX_RANGE (1u << 3)
#define MRV_SENSOR_TARGET_IN_RANGE (1u << 4)
#define MRV_SENSOR_TRUTH (1u << 5)

/* Command.mode */
enum mrv_mode {
    MRV_MODE_SEES_TARGET = 0,
    MRV_MODE_FOLLOWS_BEACON = 1,
    MRV_MODE_BLIND = 2,
    MRV_MODE_PRESCRIBED = 3,
    MRV_MODE_STOPPED = 4,
    MRV_MODE_FROZEN = 5, /* set by the world only */
    MRV_MODE_PARKED = 6, /* set by the world only */
    MRV_MODE_SEARCHING = 7
};

/* Carried by every message. 40 bytes. */
struct mrv_header {
    uint64_t run_token; /* random per run; another run's message is dropped */
    uint32_t protocol;  /* MRV_PROTOCOL_VERSION; another version is dropped */
    uint32_t _reserved; /* zero */
    uint64_t tick;      /* the tick the message belongs to */
    uint32_t sender;    /* MRV id, or MRV_WORLD_ID */
    uint32_t kind;      /* enum mrv_kind */
    uint64_t sent_ns;   /* CLOCK_MONOTONIC when published; 0 in-process */
};

/* One neighbour as the MRV senses it (body frame). 32 bytes. */
struct mrv_neighbour_obs {
    double range;     /* centre distance (m), with noise */
    double ahead;     /* range * cos(bearing) (m) */
    double left;      /* range * sin(bearing) (m) */
    uint32_t id;      /* neighbour's MRV id (diagnostics) */
    uint8_t beacon;   /* 1 if its can-see beacon was heard */
    uint8_t _pad[3];
};

/* World -> agent i, once per tick. 2,184 bytes. */
struct mrv_sensor_sample {
    struct mrv_header header;
    double time;            /* k * dt (s) */
    double odometry[2];     /* measured track rates (rad/s), Eq. 2 */
    double fix_position[2]; /* full-state fix (x, y) (m) */
    double fix_range;       /* range to target (m) */
    double fix_heading;     /* compass heading (rad) */
    double truth[3];        /* true pose, truth mode only */
    uint32_t flags;         /* MRV_SENSOR_* */
    uint32_t n_neighbours;  /* valid entries of neighbours */
    uint32_t wake_after;    /* MRV_WORLD_ID: notify the world after answering; MRV_NO_WAKE: do not */
    uint32_t recipient;     /* the MRV this sample is for */
    struct mrv_neighbour_obs neighbours[MRV_MAX_NEIGHBOURS];
};

/* Hypotheses a command carries (estimator.kind = gsf). */
#define MRV_WIRE_HYPOTHESES 8

/* One hypothesis of a Gaussian-sum estimator. 32 bytes. */
struct mrv_hypothesis {
    double estimate[3]; /* its mean (x, y, theta) */
    double weight;      /* in [0, 1] */
};

/* Agent i -> world, once per tick (and once as hello). 504 bytes. */
struct mrv_command {
    struct mrv_header header;
    double track_rates[2]; /* commanded (w_r, w_l) (rad/s) over [t_k, t_k+1] */
    double estimate[3];    /* (x, y, theta) after this tick's update */
    double covariance[6];  /* upper triangle of P: xx, xy, xt, yy, yt, tt */
    double nis;            /* normalised innovation squared; 0 without update */
    uint32_t update_dim;   /* measurement dimension (0: no update) */
    uint8_t beacon;        /* 1 if the MRV sees the target */
    uint8_t mode;          /* enum mrv_mode */
    uint8_t _pad[2];
    uint64_t received_ns;  /* agent's CLOCK_MONOTONIC when it took the sample */
    uint32_t pid;          /* hello: the agent's process id */
    uint32_t _pad2;
    uint64_t scenario_hash; /* hello: FNV-1a of the run spec's scenario TOML */
    uint32_t n_hypotheses;  /* valid entries of hypotheses, heaviest first; 0: single Gaussian */
    uint32_t _pad3;
    double mixture[3];      /* mean of the whole mixture; read only when n_hypotheses >= 1 */
    double mixture_covariance[6]; /* its covariance, upper triangle; likewise */
    struct mrv_hypothesis hypotheses[MRV_WIRE_HYPOTHESES];
};

#ifdef __cplusplus
}
#endif

#endif /* MRV_PROTOCOL_H */

// assault: mirror of src/envs/assault.rs.

struct Params {
    full_actions: u32,
    cannon_speed: f32,
    shot_speed: f32,
    bullet_speed: f32,
    heat_per_shot: f32,
    cool_per_step: f32,
    spawn_interval: u32,
    hop_interval: u32,
    ship_speed: f32,
    ship_speed_per_level: f32,
    fire_prob: f32,
    fire_prob_per_level: f32,
    ships_per_level: u32,
    life_penalty: f32,
    max_episode_steps: u32,
}

const FIELD: f32 = 160.0;
const SHIPS: u32 = 3u;
const ROWS = array<f32, 4>(45.0, 70.0, 95.0, 120.0);
const CANNON_Y: f32 = 148.0;
const CANNON_HALF_W: f32 = 6.0;
const CANNON_HALF_H: f32 = 4.0;
const SHIP_HALF_W: f32 = 7.0;
const SHIP_HALF_H: f32 = 4.0;
const SHOT_HALF_W: f32 = 1.5;
const SHOT_HALF_H: f32 = 3.0;
const MOTHER_Y: f32 = 18.0;
const MOTHER_HALF_W: f32 = 16.0;
const MOTHER_HALF_H: f32 = 6.0;
const MOTHER_SPEED: f32 = 1.0;
const CRAWL_SPEED: f32 = 1.0;
const LIVES: u32 = 4u;

struct State {
    cannon_x: f32,
    heat: f32,
    lives: u32,
    level: u32,
    destroyed: u32,
    level_count: u32,
    mother_x: f32,
    mother_dir: f32,
    spawn_timer: u32,
    ship: array<u32, SHIPS>,
    ship_x: array<f32, SHIPS>,
    ship_y: array<f32, SHIPS>,
    ship_dir: array<f32, SHIPS>,
    ship_row: array<u32, SHIPS>,
    ship_timer: array<u32, SHIPS>,
    bullet: array<u32, SHIPS>,
    bullet_x: array<f32, SHIPS>,
    bullet_y: array<f32, SHIPS>,
    shot: u32,
    shot_x: f32,
    shot_y: f32,
    side: u32,
    side_x: f32,
    side_dir: f32,
}

fn as_destroy(s: ptr<function, State>, k: u32) {
    (*s).ship[k] = 0u;
    (*s).destroyed = (*s).destroyed + 1u;
    (*s).level_count = (*s).level_count + 1u;
    if ((*s).level_count >= params.ships_per_level) {
        (*s).level = (*s).level + 1u;
        (*s).level_count = 0u;
    }
}

fn reset(rng: ptr<function, Rng>) -> State {
    var s: State;
    s.cannon_x = 0.5 * FIELD;
    s.lives = LIVES;
    s.mother_x = 0.5 * FIELD;
    s.mother_dir = select(1.0, -1.0, rng_uniform(rng) < 0.5);
    s.spawn_timer = params.spawn_interval - 1u;
    return s;
}

fn step(s: ptr<function, State>, action: vec4<f32>, rng: ptr<function, Rng>) -> StepOut {
    let p = params;
    let u_dir = rng_uniform(rng);
    var u_fire: array<f32, SHIPS>;
    for (var k = 0u; k < SHIPS; k = k + 1u) {
        u_fire[k] = rng_uniform(rng);
    }
    let a = u32(action.x);
    var mv = 0.0;
    if (a == 2u) {
        mv = 1.0;
    } else if (a == 3u) {
        mv = -1.0;
    }
    (*s).cannon_x = clamp((*s).cannon_x + mv * p.cannon_speed, CANNON_HALF_W, FIELD - CANNON_HALF_W);
    (*s).heat = max((*s).heat - p.cool_per_step, 0.0);
    var lost = false;
    if (a == 1u && (*s).shot == 0u) {
        (*s).shot = 1u;
        (*s).shot_x = (*s).cannon_x;
        (*s).shot_y = CANNON_Y - CANNON_HALF_H - SHOT_HALF_H;
        (*s).heat = (*s).heat + p.heat_per_shot;
    }
    if ((a == 4u || a == 5u) && (*s).side == 0u) {
        let dir = select(-1.0, 1.0, a == 4u);
        (*s).side = 1u;
        (*s).side_x = (*s).cannon_x + dir * CANNON_HALF_W;
        (*s).side_dir = dir;
        (*s).heat = (*s).heat + p.heat_per_shot;
    }
    if ((*s).heat >= 1.0) {
        lost = true;
    }
    var reward = 0.0;
    if ((*s).shot == 1u) {
        (*s).shot_y = (*s).shot_y - p.shot_speed;
        if ((*s).shot_y < -SHOT_HALF_H) {
            (*s).shot = 0u;
        }
        for (var k = 0u; k < SHIPS; k = k + 1u) {
            if ((*s).shot == 1u && (*s).ship[k] == 1u
                && abs((*s).shot_x - (*s).ship_x[k]) <= SHIP_HALF_W + SHOT_HALF_W
                && abs((*s).shot_y - (*s).ship_y[k]) <= SHIP_HALF_H + SHOT_HALF_H) {
                (*s).shot = 0u;
                as_destroy(s, k);
                reward = reward + 1.0;
            }
        }
    }
    if ((*s).side == 1u) {
        (*s).side_x = (*s).side_x + (*s).side_dir * p.shot_speed;
        if (!((*s).side_x >= -SHOT_HALF_W && (*s).side_x <= FIELD + SHOT_HALF_W)) {
            (*s).side = 0u;
        }
        for (var k = 0u; k < SHIPS; k = k + 1u) {
            if ((*s).side == 1u && (*s).ship[k] == 2u && abs((*s).side_x - (*s).ship_x[k]) <= SHIP_HALF_W + SHOT_HALF_W) {
                (*s).side = 0u;
                as_destroy(s, k);
                reward = reward + 1.0;
            }
        }
    }
    (*s).mother_x = (*s).mother_x + (*s).mother_dir * MOTHER_SPEED;
    if ((*s).mother_x < MOTHER_HALF_W || (*s).mother_x > FIELD - MOTHER_HALF_W) {
        (*s).mother_dir = -(*s).mother_dir;
        (*s).mother_x = clamp((*s).mother_x, MOTHER_HALF_W, FIELD - MOTHER_HALF_W);
    }
    (*s).spawn_timer = (*s).spawn_timer + 1u;
    if ((*s).spawn_timer >= p.spawn_interval) {
        for (var k = 0u; k < SHIPS; k = k + 1u) {
            if ((*s).ship[k] == 0u) {
                (*s).spawn_timer = 0u;
                (*s).ship[k] = 1u;
                (*s).ship_x[k] = (*s).mother_x;
                (*s).ship_y[k] = ROWS[0];
                (*s).ship_row[k] = 0u;
                (*s).ship_timer[k] = 0u;
                (*s).ship_dir[k] = select(1.0, -1.0, u_dir < 0.5);
                break;
            }
        }
    }
    let speed = p.ship_speed + p.ship_speed_per_level * f32((*s).level);
    let prob = min(p.fire_prob + p.fire_prob_per_level * f32((*s).level), 1.0);
    var rows = ROWS;
    for (var k = 0u; k < SHIPS; k = k + 1u) {
        if ((*s).ship[k] == 2u) {
            let d = (*s).cannon_x - (*s).ship_x[k];
            (*s).ship_x[k] = (*s).ship_x[k] + clamp(d, -CRAWL_SPEED, CRAWL_SPEED);
            if (abs((*s).cannon_x - (*s).ship_x[k]) <= CANNON_HALF_W + SHIP_HALF_W) {
                (*s).ship[k] = 0u;
                lost = true;
            }
            continue;
        }
        if ((*s).ship[k] == 0u) {
            continue;
        }
        (*s).ship_x[k] = (*s).ship_x[k] + (*s).ship_dir[k] * speed;
        if ((*s).ship_x[k] < SHIP_HALF_W || (*s).ship_x[k] > FIELD - SHIP_HALF_W) {
            (*s).ship_dir[k] = -(*s).ship_dir[k];
            (*s).ship_x[k] = clamp((*s).ship_x[k], SHIP_HALF_W, FIELD - SHIP_HALF_W);
        }
        (*s).ship_timer[k] = (*s).ship_timer[k] + 1u;
        if ((*s).ship_timer[k] >= p.hop_interval) {
            (*s).ship_timer[k] = 0u;
            if ((*s).ship_row[k] < 3u) {
                (*s).ship_row[k] = (*s).ship_row[k] + 1u;
                (*s).ship_y[k] = rows[(*s).ship_row[k]];
            } else if (p.full_actions != 0u) {
                (*s).ship[k] = 2u;
                (*s).ship_y[k] = CANNON_Y;
            }
        }
        if ((*s).ship[k] == 1u && (*s).bullet[k] == 0u && u_fire[k] < prob) {
            (*s).bullet[k] = 1u;
            (*s).bullet_x[k] = (*s).ship_x[k];
            (*s).bullet_y[k] = (*s).ship_y[k] + SHIP_HALF_H;
        }
    }
    for (var k = 0u; k < SHIPS; k = k + 1u) {
        if ((*s).bullet[k] == 0u) {
            continue;
        }
        (*s).bullet_y[k] = (*s).bullet_y[k] + p.bullet_speed;
        if (abs((*s).bullet_x[k] - (*s).cannon_x) <= CANNON_HALF_W + SHOT_HALF_W
            && abs((*s).bullet_y[k] - CANNON_Y) <= CANNON_HALF_H + SHOT_HALF_H) {
            (*s).bullet[k] = 0u;
            lost = true;
        } else if ((*s).bullet_y[k] > FIELD + SHOT_HALF_H) {
            (*s).bullet[k] = 0u;
        }
    }
    if (lost) {
        reward = reward + p.life_penalty;
        (*s).lives = (*s).lives - 1u;
        (*s).heat = 0.0;
        for (var k = 0u; k < SHIPS; k = k + 1u) {
            (*s).bullet[k] = 0u;
        }
    }
    return StepOut(reward, (*s).lives == 0u);
}

fn observe(s: State) -> Obs {
    let h = 0.5 * FIELD;
    var o: Obs;
    o.v[0] = (s.cannon_x - h) / h;
    o.v[1] = s.heat;
    o.v[2] = f32(s.lives) / f32(LIVES);
    o.v[3] = (s.mother_x - h) / h;
    for (var k = 0u; k < SHIPS; k = k + 1u) {
        let alive = s.ship[k] != 0u;
        o.v[4u + 3u * k] = f32(alive);
        o.v[5u + 3u * k] = select(0.0, (s.ship_x[k] - s.cannon_x) / FIELD, alive);
        o.v[6u + 3u * k] = select(0.0, s.ship_y[k] / FIELD, alive);
        let flying = s.bullet[k] != 0u;
        o.v[13u + 3u * k] = f32(flying);
        o.v[14u + 3u * k] = select(0.0, (s.bullet_x[k] - s.cannon_x) / FIELD, flying);
        o.v[15u + 3u * k] = select(0.0, s.bullet_y[k] / FIELD, flying);
    }
    o.v[22] = f32(s.shot);
    return o;
}

fn as_rect(sc: ptr<function, Scene>, x: f32, y: f32, hw: f32, hh: f32, level: u32) {
    scene_rect(sc, x - hw, y - hh, x + hw, y + hh, level);
}

fn draw(s: State) -> Scene {
    var sc = scene_new(view_screen(FIELD, FIELD));
    as_rect(&sc, s.mother_x, MOTHER_Y, MOTHER_HALF_W, MOTHER_HALF_H, 128u);
    for (var k = 0u; k < SHIPS; k = k + 1u) {
        if (s.ship[k] != 0u) {
            as_rect(&sc, s.ship_x[k], s.ship_y[k], SHIP_HALF_W, SHIP_HALF_H, 192u);
        }
    }
    as_rect(&sc, s.cannon_x, CANNON_Y, CANNON_HALF_W, CANNON_HALF_H, 255u);
    if (s.shot == 1u) {
        as_rect(&sc, s.shot_x, s.shot_y, SHOT_HALF_W, SHOT_HALF_H, 255u);
    }
    if (s.side == 1u) {
        as_rect(&sc, s.side_x, CANNON_Y, SHOT_HALF_H, SHOT_HALF_W, 255u);
    }
    for (var k = 0u; k < SHIPS; k = k + 1u) {
        if (s.bullet[k] != 0u) {
            as_rect(&sc, s.bullet_x[k], s.bullet_y[k], SHOT_HALF_W, SHOT_HALF_H, 255u);
        }
    }
    return sc;
}

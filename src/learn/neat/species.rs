//! Speciation, stagnation and reproduction, as neat-python's `DefaultSpeciesSet`,
//! `DefaultStagnation` and `DefaultReproduction` do them: genomes join the closest species
//! representative within `compatibility_threshold`; a species that has not improved for
//! `max_stagnation` generations is dropped (the best `species_elitism` never are); each
//! species gets offspring in proportion to its shared (adjusted) fitness, keeps its `elitism`
//! best, and breeds the rest from its top `survival_threshold`.

use super::genome::{ConnGene, Genome, GenomeCtx, Innovations, distance};
use crate::error::{Error, Result};
use rand::RngExt;
use rand::rngs::StdRng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Species {
    pub key: u64,
    pub created: usize,
    pub last_improved: usize,
    pub representative: Genome,
    /// Genome keys.
    pub members: Vec<u64>,
    pub fitness: Option<f64>,
    pub adjusted_fitness: Option<f64>,
    pub fitness_history: Vec<f64>,
}

/// The whole evolving state: what a checkpoint keeps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pool {
    pub generation: usize,
    pub genomes: BTreeMap<u64, Genome>,
    pub species: BTreeMap<u64, Species>,
    pub next_genome: u64,
    pub next_species: u64,
    pub innovations: Innovations,
    /// The fittest genome evaluated so far.
    pub best: Option<Genome>,
}

impl Pool {
    /// A fresh population (neat-python's `create_new`), speciated.
    pub fn new(c: &GenomeCtx, rng: &mut StdRng) -> Self {
        let mut p = Pool {
            generation: 0,
            genomes: BTreeMap::new(),
            species: BTreeMap::new(),
            next_genome: 1,
            next_species: 1,
            innovations: Innovations::new(c.outputs.len()),
            best: None,
        };
        p.create_new(c, rng);
        p.speciate(c);
        p
    }

    fn create_new(&mut self, c: &GenomeCtx, rng: &mut StdRng) {
        self.genomes.clear();
        for _ in 0..c.cfg.pop_size {
            let key = self.next_genome;
            self.next_genome += 1;
            self.genomes.insert(key, Genome::new(key, c, &mut self.innovations, rng));
        }
    }

    /// Place genomes into species: each species' new representative is the genome closest to
    /// its old one; every other genome joins the closest representative within the
    /// threshold, or founds a species.
    pub fn speciate(&mut self, c: &GenomeCtx) {
        let threshold = c.cfg.compatibility_threshold;
        // Each genome's genes lined up by innovation once; every distance is then a merge.
        let genes: BTreeMap<u64, Vec<&ConnGene>> =
            self.genomes.iter().map(|(&k, g)| (k, g.genes_by_innovation())).collect();
        let d = |a: u64, b: u64| distance(&genes[&a], &genes[&b], &self.genomes[&a], &self.genomes[&b], c);
        let mut unspeciated: Vec<u64> = self.genomes.keys().copied().collect();
        let mut reps: BTreeMap<u64, u64> = BTreeMap::new();
        let mut members: BTreeMap<u64, Vec<u64>> = BTreeMap::new();
        for (&sid, s) in &self.species {
            if unspeciated.is_empty() {
                break;
            }
            let rep = s.representative.genes_by_innovation();
            let (pos, _) = unspeciated
                .iter()
                .enumerate()
                .map(|(p, k)| (p, distance(&rep, &genes[k], &s.representative, &self.genomes[k], c)))
                .fold((0, f64::INFINITY), |b, x| if x.1 < b.1 { x } else { b });
            let gid = unspeciated.remove(pos);
            reps.insert(sid, gid);
            members.insert(sid, vec![gid]);
        }
        for gid in unspeciated {
            let closest = reps
                .iter()
                .map(|(&sid, &rid)| (sid, d(rid, gid)))
                .filter(|x| x.1 < threshold)
                .fold(None, |b: Option<(u64, f64)>, x| if b.is_none_or(|b| x.1 < b.1) { Some(x) } else { b });
            match closest {
                Some((sid, _)) => members.get_mut(&sid).expect("a species with a representative").push(gid),
                None => {
                    let sid = self.next_species;
                    self.next_species += 1;
                    reps.insert(sid, gid);
                    members.insert(sid, vec![gid]);
                }
            }
        }
        drop(genes);
        let generation = self.generation;
        let old = std::mem::take(&mut self.species);
        for (sid, rid) in reps {
            let representative = self.genomes[&rid].clone();
            let members = members.remove(&sid).unwrap_or_default();
            let s = match old.get(&sid) {
                Some(s) => Species { representative, members, ..s.clone() },
                None => Species {
                    key: sid,
                    created: generation,
                    last_improved: generation,
                    representative,
                    members,
                    fitness: None,
                    adjusted_fitness: None,
                    fitness_history: Vec::new(),
                },
            };
            self.species.insert(sid, s);
        }
    }

    fn fitness_of(&self, gid: u64) -> f64 {
        self.genomes[&gid].fitness.unwrap_or(f64::NEG_INFINITY)
    }

    /// Species' fitness histories updated; returns the species ids sorted by fitness
    /// (ascending) with whether each is stagnant.
    fn stagnation(&mut self, c: &GenomeCtx) -> Vec<(u64, bool)> {
        let generation = self.generation;
        let mut data: Vec<(u64, f64)> = Vec::new();
        let fits: BTreeMap<u64, Vec<f64>> =
            self.species.iter().map(|(&k, s)| (k, s.members.iter().map(|&g| self.fitness_of(g)).collect())).collect();
        for (sid, s) in self.species.iter_mut() {
            let prev = s.fitness_history.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let f = c.r.species_fitness.apply(&fits[sid]);
            s.fitness = Some(f);
            s.fitness_history.push(f);
            s.adjusted_fitness = None;
            if f > prev {
                s.last_improved = generation;
            }
            data.push((*sid, f));
        }
        data.sort_by(|a, b| a.1.total_cmp(&b.1));
        let (elitism, max_stagnation) = (c.cfg.species_elitism, c.cfg.max_stagnation);
        let mut non_stagnant = data.len();
        let len = data.len();
        data.iter()
            .enumerate()
            .map(|(idx, &(sid, _))| {
                let stagnant_time = generation - self.species[&sid].last_improved;
                let mut stagnant = non_stagnant > elitism && stagnant_time >= max_stagnation;
                if len - idx <= elitism {
                    stagnant = false;
                }
                if stagnant {
                    non_stagnant -= 1;
                }
                (sid, stagnant)
            })
            .collect()
    }

    /// The next generation from the evaluated one (every genome has its fitness); then
    /// speciated. Returns how many species were dropped as stagnant. An extinct population
    /// starts over with `reset_on_extinction`, or is an error.
    pub fn reproduce(&mut self, c: &GenomeCtx, rng: &mut StdRng) -> Result<usize> {
        let cfg = c.cfg;
        self.innovations.reset_generation();
        let status = self.stagnation(c);
        let dropped = status.iter().filter(|s| s.1).count();
        let remaining: Vec<u64> = status.iter().filter(|s| !s.1).map(|s| s.0).collect();
        if remaining.is_empty() {
            self.species.clear();
            if !cfg.reset_on_extinction {
                return Err(Error::Config(format!(
                    "NEAT: every species stagnated at generation {} (complete extinction); set neat.reset_on_extinction = true to start over",
                    self.generation
                )));
            }
            self.create_new(c, rng);
            self.generation += 1;
            self.speciate(c);
            return Ok(dropped);
        }
        // Fitness sharing: each species' mean member fitness, normalised over the range.
        let mean_fitness =
            |s: &Species| s.members.iter().map(|&g| self.fitness_of(g)).sum::<f64>() / s.members.len() as f64;
        let mut adjusted: Vec<f64> = remaining.iter().map(|sid| mean_fitness(&self.species[sid])).collect();
        if c.r.canonical_sharing {
            let min = adjusted.iter().copied().fold(f64::INFINITY, f64::min);
            if min < 0.0 {
                adjusted.iter_mut().for_each(|a| *a += min.abs() + 1e-6);
            }
        } else {
            let all: Vec<f64> = remaining
                .iter()
                .flat_map(|sid| self.species[sid].members.iter().map(|&g| self.fitness_of(g)))
                .collect();
            let min = all.iter().copied().fold(f64::INFINITY, f64::min);
            let max = all.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let range = (max - min).max(1.0);
            adjusted.iter_mut().for_each(|a| *a = (*a - min) / range);
        }
        for (sid, a) in remaining.iter().zip(&adjusted) {
            self.species.get_mut(sid).expect("a remaining species").adjusted_fitness = Some(*a);
        }
        let previous: Vec<usize> = remaining.iter().map(|sid| self.species[sid].members.len()).collect();
        let min_size = cfg.min_species_size.max(cfg.elitism);
        let spawn = if c.r.proportional_spawn {
            spawn_proportional(&adjusted, cfg.pop_size, min_size)
        } else {
            spawn_smoothed(&adjusted, &previous, cfg.pop_size, min_size)
        };
        let spawn = adjust_exact(spawn, cfg.pop_size, min_size)?;

        let old = std::mem::take(&mut self.genomes);
        let fitness = |g: u64| old[&g].fitness.unwrap_or(f64::NEG_INFINITY);
        // Each remaining species' members, best first (ties: the larger key first, as
        // neat-python's reverse sort on (fitness, key)).
        let ranked: Vec<Vec<u64>> = remaining
            .iter()
            .map(|sid| {
                let mut m = self.species[sid].members.clone();
                m.sort_by(|&a, &b| fitness(b).total_cmp(&fitness(a)).then(b.cmp(&a)));
                m
            })
            .collect();
        let mut next = BTreeMap::new();
        for (k, (&sid, mut n)) in remaining.iter().zip(spawn).enumerate() {
            n = n.max(cfg.elitism);
            let members = &ranked[k];
            for &gid in members.iter().take(cfg.elitism) {
                next.insert(gid, old[&gid].clone());
                n -= 1;
            }
            if n == 0 {
                continue;
            }
            let cutoff = ((cfg.survival_threshold * members.len() as f64).ceil() as usize).max(2).min(members.len());
            let parents = &members[..cutoff];
            for _ in 0..n {
                let p1 = parents[rng.random_range(0..parents.len())];
                let p2 = if cfg.interspecies_crossover_prob > 0.0
                    && remaining.len() > 1
                    && rng.random::<f64>() < cfg.interspecies_crossover_prob
                {
                    let others: Vec<usize> = (0..remaining.len()).filter(|&j| j != k).collect();
                    let o = &ranked[others[rng.random_range(0..others.len())]];
                    o[rng.random_range(0..o.len())]
                } else {
                    parents[rng.random_range(0..parents.len())]
                };
                let key = self.next_genome;
                self.next_genome += 1;
                let mut child = Genome::crossover(key, &old[&p1], &old[&p2], rng);
                child.mutate(c, &mut self.innovations, rng);
                next.insert(key, child);
            }
            let _ = sid;
        }
        self.species.retain(|sid, _| remaining.contains(sid));
        self.genomes = next;
        self.generation += 1;
        self.speciate(c);
        Ok(dropped)
    }
}

/// neat-python's `compute_spawn`: each species moves halfway from its previous size toward
/// its fitness-proportional share, then the amounts are normalised to the population size.
fn spawn_smoothed(adjusted: &[f64], previous: &[usize], pop_size: usize, min_size: usize) -> Vec<usize> {
    let sum: f64 = adjusted.iter().sum();
    let amounts: Vec<f64> = adjusted
        .iter()
        .zip(previous)
        .map(|(&af, &ps)| {
            let s = if sum > 0.0 { (af / sum * pop_size as f64).max(min_size as f64) } else { min_size as f64 };
            let d = (s - ps as f64) * 0.5;
            let c = round_half_even(d);
            let ps = ps as f64;
            if c.abs() > 0.0 {
                ps + c
            } else if d > 0.0 {
                ps + 1.0
            } else if d < 0.0 {
                ps - 1.0
            } else {
                ps
            }
        })
        .collect();
    let total: f64 = amounts.iter().sum();
    let norm = pop_size as f64 / total;
    amounts.iter().map(|n| (round_half_even(n * norm).max(0.0) as usize).max(min_size)).collect()
}

/// neat-python's `compute_spawn_proportional`.
fn spawn_proportional(adjusted: &[f64], pop_size: usize, min_size: usize) -> Vec<usize> {
    let sum: f64 = adjusted.iter().sum();
    adjusted
        .iter()
        .map(
            |&af| {
                if sum > 0.0 { (round_half_even(af / sum * pop_size as f64) as usize).max(min_size) } else { min_size }
            },
        )
        .collect()
}

/// neat-python's `_adjust_spawn_exact`: the amounts summed to exactly `pop_size`, adding to
/// the smallest species first and taking from the largest first, never below `min_size`.
fn adjust_exact(mut spawn: Vec<usize>, pop_size: usize, min_size: usize) -> Result<Vec<usize>> {
    let total: usize = spawn.iter().sum();
    if total == pop_size {
        return Ok(spawn);
    }
    if spawn.len() * min_size > pop_size {
        return Err(Error::invalid(
            "neat.pop_size",
            format!(
                "{pop_size} is less than species ({}) x min_species_size (or elitism) {min_size}; raise pop_size or compatibility_threshold",
                spawn.len()
            ),
        ));
    }
    let mut order: Vec<usize> = (0..spawn.len()).collect();
    if total < pop_size {
        order.sort_by_key(|&i| spawn[i]);
        let mut diff = pop_size - total;
        let mut i = 0;
        while diff > 0 {
            spawn[order[i]] += 1;
            diff -= 1;
            i = (i + 1) % order.len();
        }
    } else {
        order.sort_by_key(|&i| std::cmp::Reverse(spawn[i]));
        let mut left = total - pop_size;
        while left > 0 {
            let before = left;
            for &j in &order {
                if left > 0 && spawn[j] > min_size {
                    spawn[j] -= 1;
                    left -= 1;
                }
            }
            if left == before {
                break;
            }
        }
    }
    if spawn.iter().sum::<usize>() != pop_size {
        return Err(Error::Config(format!("NEAT: could not split pop_size {pop_size} over the species")));
    }
    Ok(spawn)
}

/// Python's `round`: halves to even.
fn round_half_even(x: f64) -> f64 {
    let r = x.round();
    if (x - x.trunc()).abs() == 0.5 { 2.0 * (x / 2.0).round() } else { r }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spawn_amounts_sum_to_the_population_and_keep_the_minimum() {
        let s = spawn_smoothed(&[0.9, 0.1, 0.0], &[50, 50, 50], 150, 2);
        let s = adjust_exact(s, 150, 2).unwrap();
        assert_eq!(s.iter().sum::<usize>(), 150);
        assert!(s[0] > 50 && s[2] < 50 && s.iter().all(|&x| x >= 2), "{s:?}");
        assert!(adjust_exact(vec![10, 10, 10], 5, 2).is_err());
        assert_eq!(round_half_even(2.5), 2.0);
        assert_eq!(round_half_even(3.5), 4.0);
        assert_eq!(round_half_even(-0.5), 0.0);
    }
}

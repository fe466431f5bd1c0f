//! The kinematic tree: every body has exactly one parent joint, the chains of parents end at
//! the ground (no cycles, nothing floating), and the joints are put in tree order (a joint
//! after the joint that moves its parent body). Also answers "is this body an ancestor of that
//! one", which decides whether a closure closes a loop.

use crate::diagnostic::{Problem, Problems};
use crate::document::Span;
use crate::linkage::BodyRef;

/// What the tree check needs of one joint.
#[derive(Debug, Clone)]
pub(crate) struct Edge {
    /// `None`: the parent did not resolve (already reported).
    pub parent: Option<BodyRef>,
    /// `None`: the child did not resolve (already reported).
    pub child: Option<usize>,
    pub name: String,
    pub header: Span,
    pub parent_span: Span,
    pub child_span: Span,
}

/// What the tree check needs of one body.
#[derive(Debug, Clone)]
pub(crate) struct Node {
    pub name: String,
    /// Where the body is named (or its table, when it has no valid name).
    pub span: Span,
    /// Its name is duplicated or reserved (reported as such): joints naming it cannot be
    /// attributed, so its parent count is not reported.
    pub ambiguous: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Reach {
    Unknown,
    /// On the current walk (cycle detection).
    Walking,
    Ground,
    /// Has no parent joint.
    Orphan,
    /// Its parent joint's parent did not resolve.
    BadParent,
    OnCycle,
    /// Hangs below an orphan or a cycle.
    Below,
}

/// The checked tree.
#[derive(Debug, Clone)]
pub(crate) struct Tree {
    /// The parent body of each body (through its first parent joint).
    up: Vec<Option<BodyRef>>,
    reach: Vec<Reach>,
    /// Joint indices in tree order; complete only when the tree is sound.
    pub order: Vec<usize>,
}

impl Tree {
    /// True when the body's chain of parents ends at the ground.
    pub fn grounded(&self, body: usize) -> bool {
        self.reach.get(body) == Some(&Reach::Ground)
    }

    /// Number of joints between `body` and the ground, when its chain of parents ends there.
    pub fn depth(&self, body: usize) -> Option<usize> {
        if !self.grounded(body) {
            return None;
        }
        let mut cur = body;
        for n in 1..=self.up.len() {
            match self.up.get(cur).copied().flatten() {
                Some(BodyRef::Ground) => return Some(n),
                Some(BodyRef::Body(p)) => cur = p,
                None => return None,
            }
        }
        None
    }

    /// True when `a` lies on the chain of parents of `b` (a body is not its own ancestor).
    pub fn is_ancestor(&self, a: usize, b: usize) -> bool {
        let mut cur = b;
        for _ in 0..self.up.len() {
            match self.up.get(cur).copied().flatten() {
                Some(BodyRef::Body(p)) if p == a => return true,
                Some(BodyRef::Body(p)) => cur = p,
                _ => return false,
            }
        }
        false
    }
}

pub(crate) fn check(bodies: &[Node], joints: &[Edge], problems: &mut Problems) -> Tree {
    let n = bodies.len();
    let mut parents: Vec<Vec<usize>> = vec![Vec::new(); n];
    for (j, e) in joints.iter().enumerate() {
        if let Some(c) = e.child
            && c < n
        {
            parents[c].push(j);
        }
    }
    let mut up: Vec<Option<BodyRef>> = vec![None; n];
    let mut parent_joint: Vec<Option<usize>> = vec![None; n];
    let mut reach = vec![Reach::Unknown; n];
    for b in 0..n {
        match parents[b].as_slice() {
            [] if bodies[b].ambiguous => reach[b] = Reach::BadParent,
            [] => {
                problems.push(
                    Problem::new(
                        bodies[b].span.clone(),
                        format!("body `{}` has no parent joint", bodies[b].name),
                        "not attached to the ground or to another body",
                    )
                    .note(format!(
                        "add a [[joints]] entry with `child = \"{}\"`",
                        bodies[b].name
                    )),
                );
                reach[b] = Reach::Orphan;
            }
            [first, rest @ ..] => {
                for &extra in rest.iter().filter(|_| !bodies[b].ambiguous) {
                    problems.push(
                        Problem::new(
                            joints[extra].child_span.clone(),
                            format!("body `{}` has more than one parent joint", bodies[b].name),
                            format!("joint `{}` is another parent", joints[extra].name),
                        )
                        .related(joints[*first].child_span.clone(), "first parent joint")
                        .note("a tree gives each body one parent joint; close loops with [[closures]]"),
                    );
                }
                parent_joint[b] = Some(*first);
                match joints[*first].parent {
                    Some(p) => up[b] = Some(p),
                    None => reach[b] = Reach::BadParent,
                }
            }
        }
    }

    // Classify every body by where its chain of parents ends.
    for start in 0..n {
        let mut path: Vec<usize> = Vec::new();
        let mut cur = start;
        let end = loop {
            match reach[cur] {
                Reach::Unknown => {}
                Reach::Walking => {
                    let from = path.iter().position(|&b| b == cur).unwrap_or(0);
                    let cycle = path.split_off(from);
                    report_cycle(bodies, joints, &parent_joint, &cycle, problems);
                    for &c in &cycle {
                        reach[c] = Reach::OnCycle;
                    }
                    break Reach::Below;
                }
                Reach::Ground => break Reach::Ground,
                _ => break Reach::Below,
            }
            reach[cur] = Reach::Walking;
            path.push(cur);
            match up[cur] {
                Some(BodyRef::Ground) => break Reach::Ground,
                Some(BodyRef::Body(p)) if p < n => cur = p,
                _ => break Reach::Below,
            }
        };
        for b in path {
            reach[b] = end;
        }
    }

    // A subtree cut off from the ground: report its root once (the orphan or cycle above it is
    // reported on its own).
    for b in 0..n {
        if reach[b] != Reach::Below {
            continue;
        }
        let (Some(BodyRef::Body(p)), Some(j)) = (up[b], parent_joint[b]) else {
            continue;
        };
        if matches!(reach.get(p), Some(Reach::Orphan | Reach::OnCycle)) {
            let why = if reach[p] == Reach::Orphan {
                format!("`{}` has no parent joint", bodies[p].name)
            } else {
                format!("`{}` is on a cycle of joints", bodies[p].name)
            };
            problems.push(
                Problem::new(
                    joints[j].parent_span.clone(),
                    format!("body `{}` is not reachable from the ground", bodies[b].name),
                    format!("{why}, so nothing below it is connected to the ground"),
                )
                .note("every chain of parent joints must end at `ground`"),
            );
        }
    }

    let sound = reach.iter().all(|r| *r == Reach::Ground)
        && parents.iter().all(|p| p.len() == 1)
        && joints
            .iter()
            .all(|e| e.child.is_some() && e.parent.is_some());
    let order = if sound {
        tree_order(joints, &parent_joint)
    } else {
        Vec::new()
    };
    Tree { up, reach, order }
}

/// Joints so that each comes after the joint moving its parent body, otherwise in spec order.
fn tree_order(joints: &[Edge], parent_joint: &[Option<usize>]) -> Vec<usize> {
    let mut emitted = vec![false; joints.len()];
    let mut order = Vec::with_capacity(joints.len());
    for start in 0..joints.len() {
        // The chain of not-yet-emitted joints above `start`, emitted top-down.
        let mut chain = Vec::new();
        let mut j = start;
        while !emitted[j] && chain.len() <= joints.len() {
            chain.push(j);
            match joints[j].parent {
                Some(BodyRef::Body(p)) => match parent_joint.get(p).copied().flatten() {
                    Some(pj) => j = pj,
                    None => break,
                },
                _ => break,
            }
        }
        for &j in chain.iter().rev() {
            if !emitted[j] {
                emitted[j] = true;
                order.push(j);
            }
        }
    }
    order
}

fn report_cycle(
    bodies: &[Node],
    joints: &[Edge],
    parent_joint: &[Option<usize>],
    cycle: &[usize],
    problems: &mut Problems,
) {
    // `cycle` lists bodies child → parent; print it parent → child.
    let mut names: Vec<String> = cycle
        .iter()
        .rev()
        .map(|&b| format!("`{}`", bodies[b].name))
        .collect();
    if let Some(first) = names.first().cloned() {
        names.push(first);
    }
    // Point at the joint of the cycle written first in the file.
    let Some(j) = cycle
        .iter()
        .filter_map(|&b| parent_joint[b])
        .min_by_key(|&j| joints[j].header.start)
    else {
        return;
    };
    let message = if cycle.len() == 1 {
        format!(
            "joint `{}` makes body `{}` its own parent",
            joints[j].name, bodies[cycle[0]].name
        )
    } else {
        format!("the joint tree has a cycle: {}", names.join(" → "))
    };
    problems.push(
        Problem::new(
            joints[j].parent_span.clone(),
            message,
            "this parent closes the cycle",
        )
        .note("every chain of parent joints must end at `ground`; close loops with [[closures]]"),
    );
}

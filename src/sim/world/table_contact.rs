//! How the table treats a hand link inside it: rapier pushes penetrating bodies apart, while the
//! reference's RaiSim world runs with `world_->setERP(0.0)` (`raisimGymTorch/env/envs/dgrasp/
//! Environment.hpp` line 27: no error reduction), so a hand placed inside the table is only kept
//! from going deeper, not ejected. Synthesised and image-based labels start many hands there
//! (the grasp moved back by the object-to-wrist vector); with the push-out the hand lands on the
//! table top and cannot reach a grasp whose wrist lies below it.

use super::GROUP_HAND;
use rapier3d::prelude::*;

/// Contact hook that leaves the hand's penetration of the table uncorrected: every solver
/// contact of a hand–table pair is given a separation of at least 0, so the solver stops the
/// link from moving further in but never pushes it out. Active only on the table collider's
/// pairs when that collider has [`ActiveHooks::MODIFY_SOLVER_CONTACTS`].
#[derive(Clone, Copy, Debug)]
pub(super) struct HandStaysInTable {
    /// The table's collider.
    pub table: ColliderHandle,
}

impl PhysicsHooks for HandStaysInTable {
    fn modify_solver_contacts(&self, context: &mut ContactModificationContext) {
        let other = if context.collider1 == self.table {
            context.collider2
        } else if context.collider2 == self.table {
            context.collider1
        } else {
            return;
        };
        let is_hand = context
            .colliders
            .get(other)
            .is_some_and(|c| c.collision_groups().memberships.intersects(GROUP_HAND));
        if !is_hand {
            return;
        }
        if let Some(manifold) = context.rigid_mut() {
            for contact in manifold.solver_contacts.iter_mut() {
                contact.dist = contact.dist.max(0.0);
            }
        }
    }
}

//! Branches that a pipeline's override constants decide, removed from the naga IR before the
//! SPIR-V is written.
//!
//! naga's `process_overrides` turns each override (`USE_BVH`, `ALPHA_CUTOUTS`, …) into a
//! constant but keeps both arms of every `if` on it, so the SPIR-V of the BVH pipeline still
//! holds the array loop and its inlined alpha test per ray. lavapipe (Mesa 22.3) lowers all of it
//! before its own dead-code elimination: without this pass the textured Crytek Sponza pipeline
//! compiled in 0.94–1.09 s, with it in 0.28–0.32 s (docs/experiments.md has the command).
//! [`fold_constant_branches`] keeps only the taken arm of an `if` whose condition is a
//! constant (or a `!`, `&&`, `||` that constants decide: naga expressions have no side
//! effects, calls being statements), and `naga::compact` then drops the functions no longer
//! called. The pipeline computes exactly what it did: the removed code could not run.

use naga::{
    Arena, BinaryOperator, Block, Constant, Expression, Function, Handle, Literal, Module,
    Statement, UnaryOperator,
};

/// Replaces every `if` on a constant condition by its taken arm, in every function and entry
/// point of `module`; returns how many it replaced.
pub fn fold_constant_branches(module: &mut Module) -> usize {
    let Module {
        functions,
        entry_points,
        constants,
        global_expressions,
        ..
    } = module;
    let mut folded = 0;
    let bodies = functions
        .iter_mut()
        .map(|(_, f)| f)
        .chain(entry_points.iter_mut().map(|e| &mut e.function));
    for f in bodies {
        let Function {
            expressions, body, ..
        } = f;
        let c = Constants {
            expressions,
            constants,
            global_expressions,
        };
        folded += fold_block(body, &c);
    }
    folded
}

/// What [`Constants::bool`] reads: one function's expressions and the module's constants.
struct Constants<'a> {
    expressions: &'a Arena<Expression>,
    constants: &'a Arena<Constant>,
    global_expressions: &'a Arena<Expression>,
}

impl Constants<'_> {
    /// The value of boolean expression `e` if constants alone decide it.
    fn bool(&self, e: Handle<Expression>) -> Option<bool> {
        match self.expressions[e] {
            Expression::Literal(Literal::Bool(b)) => Some(b),
            Expression::Constant(c) => match self.global_expressions[self.constants[c].init] {
                Expression::Literal(Literal::Bool(b)) => Some(b),
                _ => None,
            },
            Expression::Unary {
                op: UnaryOperator::LogicalNot,
                expr,
            } => self.bool(expr).map(|b| !b),
            Expression::Binary {
                op: op @ (BinaryOperator::LogicalAnd | BinaryOperator::LogicalOr),
                left,
                right,
            } => {
                // `false && x` is false and `true || x` true whatever x is; otherwise both
                // sides must be known (and then equal the identity element: the result is it).
                let absorbing = op == BinaryOperator::LogicalOr;
                let (l, r) = (self.bool(left), self.bool(right));
                if l == Some(absorbing) || r == Some(absorbing) {
                    Some(absorbing)
                } else {
                    l.and(r)
                }
            }
            _ => None,
        }
    }
}

fn fold_block(block: &mut Block, c: &Constants) -> usize {
    let mut folded = 0;
    let mut out = Block::with_capacity(block.len());
    for (mut s, span) in std::mem::take(block).span_into_iter() {
        match &mut s {
            Statement::If {
                condition,
                accept,
                reject,
            } => {
                if let Some(taken) = c.bool(*condition) {
                    let mut arm = std::mem::take(if taken { accept } else { reject });
                    folded += 1 + fold_block(&mut arm, c);
                    // A block statement keeps the arm's scope; `break` and `continue` in it
                    // still belong to the enclosing loop or switch.
                    out.push(Statement::Block(arm), span);
                    continue;
                }
                folded += fold_block(accept, c) + fold_block(reject, c);
            }
            Statement::Block(b) => folded += fold_block(b, c),
            Statement::Loop {
                body, continuing, ..
            } => folded += fold_block(body, c) + fold_block(continuing, c),
            Statement::Switch { cases, .. } => {
                for case in cases {
                    folded += fold_block(&mut case.body, c);
                }
            }
            _ => {}
        }
        out.push(s, span);
    }
    *block = out;
    folded
}

#[cfg(test)]
mod tests {
    use naga::back::pipeline_constants::process_overrides;
    use naga::valid::{Capabilities, ValidationFlags, Validator};

    const SOURCE: &str = "
        override FLAG: bool = true;
        override OTHER: bool = true;
        @group(0) @binding(0) var<storage, read_write> out: array<u32>;
        fn when_set() -> u32 { return 3u; }
        fn when_clear() -> u32 { return 7u; }
        @compute @workgroup_size(1)
        fn main(@builtin(global_invocation_id) id: vec3<u32>) {
            var v = 0u;
            if FLAG { v = when_set(); } else { v = when_clear(); }
            if !FLAG && id.x == 0u { v += 10u; }
            if OTHER && id.x == 0u { v += 1u; }
            out[id.x] = v;
        }";

    /// Folds the module with FLAG = `flag` (OTHER true); the replaced branches and the
    /// functions left.
    fn folded(flag: bool) -> (usize, Vec<String>) {
        let module = naga::front::wgsl::parse_str(SOURCE).unwrap();
        let mut v = Validator::new(ValidationFlags::all(), Capabilities::empty());
        let info = v.validate(&module).unwrap();
        let constants = [("FLAG".to_string(), f64::from(u8::from(flag)))].into();
        let stage = Some((naga::ShaderStage::Compute, "main"));
        let (module, _) = process_overrides(&module, &info, stage, &constants).unwrap();
        let mut module = module.into_owned();
        let n = super::fold_constant_branches(&mut module);
        naga::compact::compact(&mut module, naga::compact::KeepUnused::No);
        v.validate(&module).expect("still valid");
        let names = module.functions.iter().filter_map(|(_, f)| f.name.clone());
        (n, names.collect())
    }

    /// The arm a constant decides is kept, the other goes with the function only it called; a
    /// `!FLAG && x` folds when FLAG is set, an `OTHER && x` never does (x is not a constant).
    #[test]
    fn constant_branches_keep_only_their_taken_arm() {
        assert_eq!(folded(true), (2, vec!["when_set".to_string()]));
        // FLAG clear: `!FLAG && x` depends on x, so only the first `if` folds.
        assert_eq!(folded(false), (1, vec!["when_clear".to_string()]));
    }
}

//! Named, ordered sets of terms that can be switched on and off without reallocation.

use crate::error::OcpError;

/// One named term of a [`TermSet`].
pub struct Term<T: ?Sized> {
    name: String,
    weight: f64,
    active: bool,
    term: Box<T>,
}

impl<T: ?Sized> Term<T> {
    /// The term's name.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The term itself.
    pub fn term(&self) -> &T {
        &self.term
    }
    /// The term itself, mutably (to change its own parameters between solves).
    pub fn term_mut(&mut self) -> &mut T {
        &mut self.term
    }
    /// Multiplies the term's contribution (value and derivatives): finite and non-negative,
    /// 1 by default. Set it through [`TermSet::set_weight`], which checks it.
    pub fn weight(&self) -> f64 {
        self.weight
    }
    /// Whether the term contributes at all (default `true`); see [`TermSet::set_active`].
    pub fn active(&self) -> bool {
        self.active
    }
    /// `weight` when active, else `0`.
    pub fn effective_weight(&self) -> f64 {
        if self.active {
            self.weight
        } else {
            0.0
        }
    }
}

/// An ordered set of boxed terms, each with a unique name, a weight and an active flag.
///
/// # Examples
/// ```
/// use ocp_core::{Cost, QuadraticTrackingCost, TermSet};
/// let mut costs: TermSet<dyn Cost> = TermSet::new();
/// costs.add("track", Box::new(QuadraticTrackingCost::diagonal(&[1.0], &[0.1]).unwrap())).unwrap();
/// assert!(costs.add("track", Box::new(QuadraticTrackingCost::diagonal(&[1.0], &[0.1]).unwrap())).is_err());
/// costs.set_active("track", false).unwrap();
/// assert!(costs.set_active("nope", true).is_err());
/// ```
pub struct TermSet<T: ?Sized> {
    terms: Vec<Term<T>>,
}

impl<T: ?Sized> Default for TermSet<T> {
    fn default() -> Self {
        Self { terms: Vec::new() }
    }
}

impl<T: ?Sized> TermSet<T> {
    /// An empty set.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a term, active with weight 1.
    ///
    /// # Errors
    /// [`OcpError::DuplicateName`] when a term of that name exists.
    pub fn add(&mut self, name: impl Into<String>, term: Box<T>) -> Result<(), OcpError> {
        let name = name.into();
        if self.index_of(&name).is_some() {
            return Err(OcpError::DuplicateName(name));
        }
        self.terms.push(Term {
            name,
            weight: 1.0,
            active: true,
            term,
        });
        Ok(())
    }

    /// Removes and returns a term.
    ///
    /// # Errors
    /// [`OcpError::UnknownName`].
    pub fn remove(&mut self, name: &str) -> Result<Box<T>, OcpError> {
        let i = self
            .index_of(name)
            .ok_or_else(|| OcpError::UnknownName(name.to_string()))?;
        Ok(self.terms.remove(i).term)
    }

    /// Switches a term on or off.
    ///
    /// # Errors
    /// [`OcpError::UnknownName`].
    pub fn set_active(&mut self, name: &str, active: bool) -> Result<(), OcpError> {
        self.get_mut(name)?.active = active;
        Ok(())
    }

    /// Sets a term's weight.
    ///
    /// # Errors
    /// [`OcpError::UnknownName`], or [`OcpError::InvalidValue`] for a non-finite or negative
    /// weight.
    pub fn set_weight(&mut self, name: &str, weight: f64) -> Result<(), OcpError> {
        if !(weight >= 0.0 && weight.is_finite()) {
            return Err(OcpError::invalid(
                format!("weight of '{name}'"),
                format!("must be finite and >= 0, got {weight}"),
            ));
        }
        self.get_mut(name)?.weight = weight;
        Ok(())
    }

    /// The term of that name.
    ///
    /// # Errors
    /// [`OcpError::UnknownName`].
    pub fn get(&self, name: &str) -> Result<&Term<T>, OcpError> {
        self.terms
            .iter()
            .find(|t| t.name == name)
            .ok_or_else(|| OcpError::UnknownName(name.to_string()))
    }

    /// The term of that name, mutably.
    ///
    /// # Errors
    /// [`OcpError::UnknownName`].
    pub fn get_mut(&mut self, name: &str) -> Result<&mut Term<T>, OcpError> {
        self.terms
            .iter_mut()
            .find(|t| t.name == name)
            .ok_or_else(|| OcpError::UnknownName(name.to_string()))
    }

    /// Position of a term in the set.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.terms.iter().position(|t| t.name == name)
    }

    /// Number of terms (active or not).
    pub fn len(&self) -> usize {
        self.terms.len()
    }

    /// Whether the set is empty.
    pub fn is_empty(&self) -> bool {
        self.terms.is_empty()
    }

    /// The terms in order.
    pub fn iter(&self) -> std::slice::Iter<'_, Term<T>> {
        self.terms.iter()
    }

    /// The terms in order, mutably.
    pub fn iter_mut(&mut self) -> std::slice::IterMut<'_, Term<T>> {
        self.terms.iter_mut()
    }
}

impl<'a, T: ?Sized> IntoIterator for &'a TermSet<T> {
    type Item = &'a Term<T>;
    type IntoIter = std::slice::Iter<'a, Term<T>>;
    fn into_iter(self) -> Self::IntoIter {
        self.terms.iter()
    }
}

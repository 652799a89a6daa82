// The DAG's bytes by HTTP Range requests, one section at a time, with the
// bytes counted as they arrive. Every request carries If-Range with the
// checksum the /meta gave (the ETag): a file rebuilt meanwhile answers 200
// with the whole new file instead, and the stream stops and says so rather
// than mixing levels of two files. No cookies or credentials go with them.
// A server that sends nothing for `stallSeconds` (the answer's head or the
// next bytes of its body) ends the request with a message: a stalled server
// never leaves the page waiting with no word.

export class StreamError extends Error {}

export let stallSeconds = 30;
export function setStallSeconds(seconds) {
  stallSeconds = seconds;
}

// fetch(url, init) whose answer and body each come within stallSeconds of
// the last progress: {response, read()}; read() is the body reader's read.
export async function fetchWatched(url, init) {
  const abort = new AbortController();
  let timer = 0;
  const arm = () => {
    clearTimeout(timer);
    timer = setTimeout(() => abort.abort(), stallSeconds * 1000);
  };
  const stalled = (e) => {
    clearTimeout(timer);
    if (abort.signal.aborted) throw new StreamError(`${url}: the server sent nothing for ${stallSeconds} s: reload the page`);
    throw e;
  };
  arm();
  const response = await fetch(url, { ...init, signal: abort.signal }).catch(stalled);
  arm();
  // An answer without a body (204, 304) reads as an empty one.
  const reader = response.body ? response.body.getReader() : { read: async () => ({ done: true }), cancel: async () => {} };
  const read = async () => {
    const chunk = await reader.read().catch(stalled);
    if (chunk.done) clearTimeout(timer);
    else arm();
    return chunk;
  };
  const cancel = () => {
    clearTimeout(timer);
    reader.cancel().catch(() => {});
  };
  return { response, read, cancel };
}

// The body of `url` as text, at most maxBytes of it (a /meta or a shader: a
// proxy that sends without end is stopped, not held in memory); an answer
// that is not 2xx throws its JSON "error" or its status.
export async function fetchText(url, maxBytes) {
  const { response, read, cancel } = await fetchWatched(url, { credentials: 'omit', referrerPolicy: 'no-referrer' });
  const decoder = new TextDecoder();
  let body = '', got = 0;
  for (let chunk = await read(); !chunk.done; chunk = await read()) {
    got += chunk.value.length;
    if (got > maxBytes) {
      cancel();
      throw new StreamError(`${url}: the answer passes ${maxBytes} bytes, more than it can hold: the server or a proxy is not svodag-serve`);
    }
    body += decoder.decode(chunk.value, { stream: true });
  }
  body += decoder.decode();
  if (!response.ok) throw new StreamError(`${url}: ${errorOf(body) || `the server answered ${response.status}`}`);
  return body;
}

// The "error" of a JSON error answer, or null.
function errorOf(body) {
  try {
    const error = JSON.parse(body).error;
    return typeof error === 'string' ? error : null;
  } catch (ignored) {
    return null;  // not JSON: the status says it
  }
}

// The bytes [offset, offset + length) of the DAG at `url`, the file of
// `file` = {checksum, bytes} (the /meta's); onBytes(n) is called for every
// n bytes received. An answer from another file (its ETag or its size not
// the /meta's: a proxy or cache that ignores If-Range) stops the stream.
export async function fetchRange(url, file, offset, length, onBytes) {
  const { response, read, cancel } = await fetchWatched(url, {
    headers: { Range: `bytes=${offset}-${offset + length - 1}`, 'If-Range': `"${file.checksum}"` },
    credentials: 'omit',
    referrerPolicy: 'no-referrer',
    cache: 'no-store',
  });
  const refuse = (message) => {
    cancel();
    throw new StreamError(message);
  };
  const changed = 'the DAG changed on the server while it streamed: reload the page';
  if (response.status === 200) refuse(changed);
  if (response.status !== 206) {
    // The server's own word where it gives one (a DAG rewritten in place and not valid now).
    let error = null;
    if (/json/.test(response.headers.get('Content-Type') || '')) error = errorOf(await readAtMost(read, cancel, 64 * 1024));
    refuse(`the server answered ${response.status} to a range of the DAG${error ? `: ${error}` : ''}`);
  }
  const etag = response.headers.get('ETag');
  const range = response.headers.get('Content-Range') || '';
  const match = /^bytes (\d+)-(\d+)\/(\d+)$/.exec(range);
  if ((etag !== null && etag !== `"${file.checksum}"`) || (match && Number(match[3]) !== file.bytes)) refuse(changed);
  if (!match || Number(match[1]) !== offset || Number(match[2]) !== offset + length - 1)
    refuse(`the server sent the range "${range}", not bytes ${offset}-${offset + length - 1}`);
  const bytes = new Uint8Array(length);
  let got = 0;
  for (;;) {
    const { done, value } = await read();
    if (done) break;
    if (got + value.length > length) refuse('the server sent more bytes than the range holds');
    bytes.set(value, got);
    got += value.length;
    onBytes(value.length);
  }
  if (got !== length) throw new StreamError(`the range ended after ${got} of ${length} bytes`);
  return bytes;
}

// At most `limit` bytes of a body, as text (the rest left unread).
async function readAtMost(read, cancel, limit) {
  const decoder = new TextDecoder();
  let body = '', got = 0;
  for (let chunk = await read(); !chunk.done && got < limit; chunk = await read()) {
    got += chunk.value.length;
    body += decoder.decode(chunk.value, { stream: true });
  }
  cancel();
  return body + decoder.decode();
}
